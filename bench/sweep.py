"""``dbnimit bench sweep``: how sweeps scale — one workload on 1 process, N local processes and a local Ray.

The workload is real sweep items: ``--workload tasks`` the contexts of a thesis task reproduced and
executed on Zora (:func:`dbnimit.sweep.study.context_item`, seconds per item), ``--workload folds`` the
leave-one-out folds of the pbdlib letters (:func:`dbnimit.bench.real.leave_one_out_groups`, tens of ms per
item: the engines' overhead shows). Skills / data are prepared once; every engine then runs the same
items in this process's wall clock, start-up of workers (and of Ray) included, as a user would see it.
Times are reported as ratios against a pool of 1 worker process in the same invocation (the same engine
as N workers, single-threaded BLAS; the in-process serial run is shown too); the records of every engine
are checked identical (all fields but the wall-clock ones).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

NAME = "sweep"
HELP = "Scaling of sweeps: 1 process vs N local processes vs a local Ray, on real items (ratios)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--workload", choices=("tasks", "folds"), default="tasks",
                        help="task contexts on Zora (seconds per item) or letter folds (ms per item)")
    parser.add_argument("--task", default="whiteboard", help="thesis task of --workload tasks (default: %(default)s)")
    parser.add_argument("--items", type=int, default=16, help="items of --workload tasks (default: %(default)s)")
    parser.add_argument("--letters", type=int, default=6, help="letters of --workload folds (10 folds each)")
    parser.add_argument("--data", type=Path, default=None, help="pbdlib data folder (--workload folds)")
    parser.add_argument("--workers", type=int, default=2, help="processes / Ray CPUs compared with 1 (default: 2)")
    parser.add_argument("--no-ray", action="store_true", help="leave out the local Ray run")
    parser.add_argument("--repeat", type=int, default=1,
                        help="rounds over the engines, interleaved; the table shows each engine's fastest round "
                             "(the least disturbed by other load on the machine) and the median (default: 1)")


def _burn(n: int) -> float:
    """A pure-Python CPU-bound loop (no BLAS, no I/O): the control of how much parallelism the machine gives."""
    total = 0
    for i in range(n):
        total += i * i
    return float(total)


def cpu_control(workers: int, n: int = 10_000_000) -> float:
    """Wall time of ``workers`` copies of :func:`_burn` on as many processes over one copy on one process:
    1.0 where the cores are free, ``workers`` where the processes only take turns (other load)."""
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing

    walls = []
    for w in (1, workers):
        with ProcessPoolExecutor(w, mp_context=multiprocessing.get_context("spawn")) as pool:
            list(pool.map(_burn, [1000] * w))                  # processes started before the clock
            started = time.perf_counter()
            list(pool.map(_burn, [n] * w))
            walls.append(time.perf_counter() - started)
    return walls[1] / walls[0]


def _strip(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if not k.endswith("seconds")} for r in records]


def _workload(args: argparse.Namespace):
    """(item function, items, shared) of the chosen workload."""
    from dbnimit.sweep import make_items

    if args.workload == "tasks":
        from dbnimit.bench.tasks import _skill, _variants
        from dbnimit.execution import sample_contexts
        from dbnimit.sweep.study import context_item

        variants = _variants(sample_contexts(args.task, args.items, seed=100), args.task, obstacles=False)
        params = [{"task": args.task, "index": k, "method": "batch"} for k in range(len(variants))]
        shared = {"skills": {args.task: _skill(args.task, 0, False)}, "variants": {args.task: variants}}
        return context_item, make_items(params), shared
    from dbnimit.bench import real
    from dbnimit.errors import ConfigError
    from dbnimit.pbdlib import default_data_folder, load_letters

    folder = args.data or default_data_folder()
    if folder is None:
        raise ConfigError("--data: expected the pbdlib data folder (none in the data cache; run: dbnimit data fetch pbdlib)")
    letters = Path(folder) / "letters"
    files = sorted(letters.glob("*.npz"))[:args.letters]
    groups = {f.stem: [real.with_endpoint_frames(d) for d in load_letters(f)[:real.LETTER_DEMOS]] for f in files}
    task = real.shipped_task("letters")
    shared = {"task": task, "groups": groups, "options": {"regression": None, "method": "fusion",
                                                          "bandwidth_grid": None, "shrinkage_grid": None, "ridge": None}}
    params = [{"group": g, "fold": i} for g, d in groups.items() for i in range(len(d))]
    return real._fold_item, make_items(params), shared


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from dbnimit.sweep import run_items

    from dbnimit.sweep.engines import processes

    fn, items, shared = _workload(args)

    def timed_pool(n: int) -> list[dict]:
        out = sorted(processes(fn, items, shared, n), key=lambda x: x[0])
        return [{**r, "seconds": s} for _, r, s in out]

    engines = [("this process (serial)", lambda: run_items(fn, items, shared, progress=False, workers=1)),
               ("1 worker process", lambda: timed_pool(1)),
               (f"{args.workers} worker processes", lambda: timed_pool(args.workers))]
    if not args.no_ray:
        engines.append((f"Ray local, {args.workers} CPUs",
                        lambda: run_items(fn, items, shared, progress=False, workers=args.workers, ray="local")))
    walls: dict[str, list[float]] = {label: [] for label, _ in engines}
    items_s: dict[str, float] = {}
    reference, same = None, {label: True for label, _ in engines}
    for round_ in range(max(args.repeat, 1)):
        for label, go in engines:
            started = time.perf_counter()
            records = go()
            walls[label].append(time.perf_counter() - started)
            items_s[label] = float(np.median([r["seconds"] for r in records]))
            same[label] &= reference is None or _strip(records) == reference
            reference = reference if reference is not None else _strip(records)
            print(f"round {round_ + 1}, {label}: {walls[label][-1]:.1f} s", flush=True)
    base = min(walls["1 worker process"])
    rows = [(label, min(w), float(np.median(w)), min(w) / base, items_s[label], same[label]) for label, w in walls.items()]
    control = cpu_control(args.workers)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nWorkload {args.workload} ({len(items)} items), {os.cpu_count()} cores, load average {load:.1f} at the end.\n")
    print("| engine | wall s (fastest) | wall s (median) | ratio vs 1 worker process (fastest) | "
          "median item s (in its worker) | same records |")
    print("|---|---|---|---|---|---|")
    for label, fastest, median, ratio, item, ok in rows:
        print(f"| {label} | {fastest:.1f} | {median:.1f} | {ratio:.2f} | {item:.3f} | {'yes' if ok else 'NO'} |")
    if not args.no_ray:
        print(f"\nRay local / {args.workers} worker processes (fastest rounds): {rows[3][1] / rows[2][1]:.2f}")
    print(f"Control (CPU-bound pure-Python loop): {args.workers} copies on {args.workers} processes take "
          f"{control:.2f}x the wall time of 1 copy on 1 process (1.00 = free cores, {args.workers}.00 = none).")
    return 0 if all(r[5] for r in rows) else 1

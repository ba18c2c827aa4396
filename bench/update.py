"""``dbnimit bench update``: adding a demonstration by ``Skill.update`` against learning again from all of them.

On the pbdlib letters (first 10 demos of each letter, tasks/letters.yaml) and reach_target (its 9 demos,
tasks/reach_target.yaml), with and without the trajectory model: the time of ``skill.update(last)`` from the
skill of the first N − 1 against ``learn(task, all N)``, in the same process (median of ``--repeat`` runs);
the largest difference of their constraints' means (relative to the constraint's standard deviation) and of
their reproductions of a scene (the trajectory model's conditioned mean for the last demo's scene). And the
study of how the reproduction improves as demonstrations arrive: per letter, the skill grown by updates from
2 to 9 demos reproduces the 10th (held out; RMSE as in ``bench real``), with the blended-mean baseline of the
same demos beside it (``--plot`` draws it).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..fileio import write_json
from ..learning import learn

NAME = "update"
HELP = "Skill.update (one more demonstration) against a full re-learn: time, difference, RMSE as demos arrive."


def _median_seconds(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def _difference(a, b) -> float:
    """Largest |mean difference| / σ over every relation, slice and dimension."""
    return float(max(np.max(np.abs(ra.mean - rb.mean) / np.sqrt(rb.var)) for ra, rb in zip(a.relations, b.relations)))


def _conditioned(skill, demo) -> np.ndarray:
    from ..learning.trajectory import demonstration_scene, scene_frames

    frames = scene_frames(skill.relations, demonstration_scene(demo), skill.seconds, skill.duration)
    return skill.trajectory.condition(*frames)[0]


def timing_rows(sets: dict, repeat: int) -> list[dict]:
    """Per data set and model: update vs re-learn seconds, their ratio and the largest differences."""
    rows = []
    for name, (task, groups) in sets.items():
        for trajectory in (False, True):
            upd, full, diff, repro = [], [], [], []
            for demos in groups:
                base = learn(task, demos[:-1], trajectory=trajectory)
                tu, updated = _median_seconds(lambda: base.update(demos[-1]), repeat)
                tf, relearned = _median_seconds(lambda: learn(task, demos, trajectory=trajectory), repeat)
                upd.append(tu)
                full.append(tf)
                diff.append(_difference(updated, relearned))
                if trajectory:
                    repro.append(float(np.max(np.abs(_conditioned(updated, demos[-1]) - _conditioned(relearned, demos[-1])))))
            rows.append({"data": name, "trajectory_model": trajectory, "demos": len(groups[0]),
                         "update_seconds": float(np.sum(upd)), "relearn_seconds": float(np.sum(full)),
                         "ratio": float(np.sum(upd) / np.sum(full)), "max_mean_difference_sigma": float(max(diff)),
                         "max_reproduction_difference": float(max(repro)) if repro else None})
    return rows


def growth_rows(task, groups: dict) -> list[dict]:
    """Per number of demos N = 2..9: mean over letters of the RMSE of the 10th demo, reproduced by the skill grown by
    updates (the trajectory model's conditioned mean, and the per-slice fusion), and of the blended mean of the same
    N demos."""
    from ..fusion import fuse
    from ..learning.trajectory import demonstration_scene
    from .real import blended_mean, trajectory_errors

    curves: dict[int, list[tuple[float, float]]] = {}
    for demos in groups.values():
        held, train = demos[-1], demos[:-1]
        skill = learn(task, train[:2], trajectory=True)
        for n in range(2, len(train) + 1):
            if n > 2:
                skill = skill.update(train[n - 1])
            rmse = trajectory_errors(_conditioned(skill, held), held.effector.position)[0]
            fused = trajectory_errors(fuse(skill, demonstration_scene(held)).mean, held.effector.position)[0]
            base = trajectory_errors(blended_mean(task, train[:n], held), held.effector.position)[0]
            curves.setdefault(n, []).append((rmse, fused, base))
    return [{"demos": n, "rmse": float(np.mean([r[0] for r in v])), "fusion_rmse": float(np.mean([r[1] for r in v])),
             "baseline_rmse": float(np.mean([r[2] for r in v]))} for n, v in sorted(curves.items())]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, default=None,
                        help="pbdlib data folder (default: the shared folder, as bench real finds it)")
    parser.add_argument("--letters", type=int, default=13, help="how many letters (A, B, ...; default: %(default)s)")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per measurement (median; default: %(default)s)")
    parser.add_argument("--plot", type=Path, default=None, help="write the RMSE-against-demos plot (PNG) here")
    parser.add_argument("--json", type=Path, default=None, help="write the results as JSON here")


def run(args: argparse.Namespace) -> int:
    from ..pbdlib import default_data_folder, load_letters, load_reach_target
    from .real import LETTER_DEMOS, shipped_task, with_endpoint_frames

    folder = args.data if args.data is not None else default_data_folder()
    if folder is None or not Path(folder).is_dir():
        raise ConfigError(f"--data: expected the pbdlib data folder, got {folder}")
    if args.repeat < 1 or args.letters < 1:
        raise ConfigError(f"--repeat / --letters: expected at least 1, got {args.repeat} / {args.letters}")
    folder = Path(folder)
    files = sorted((folder / "letters").glob("*.npz"))[: args.letters]
    if not files:
        raise ConfigError(f"--data: expected letters/*.npz in {folder}")
    letters = {f.stem: [with_endpoint_frames(d) for d in load_letters(f)][:LETTER_DEMOS] for f in files}
    letters_task, reach_task = shipped_task("letters"), shipped_task("reach")
    sets = {"letters": (letters_task, list(letters.values()))}
    if (folder / "reach_target").is_dir():
        sets["reach_target"] = (reach_task, [load_reach_target(folder / "reach_target")])
    started = time.perf_counter()
    rows = timing_rows(sets, args.repeat)
    growth = growth_rows(letters_task, letters)
    out = {"timing": rows, "growth": growth, "seconds": time.perf_counter() - started}
    print(f"{'data':<13} {'traj.':>5} {'demos':>5} {'update s':>9} {'relearn s':>9} {'ratio':>6} {'Δmean/σ':>9} {'Δrepro':>9}")
    for r in rows:
        repro = "-" if r["max_reproduction_difference"] is None else f"{r['max_reproduction_difference']:.1e}"
        print(f"{r['data']:<13} {'yes' if r['trajectory_model'] else 'no':>5} {r['demos']:5d} {r['update_seconds']:9.3f} "
              f"{r['relearn_seconds']:9.3f} {r['ratio']:6.3f} {r['max_mean_difference_sigma']:9.1e} {repro:>9}")
    print("letters, RMSE of the 10th demo reproduced by the skill grown by updates: conditioned mean / fusion / "
          "blended mean of the same demos")
    for g in growth:
        print(f"  N={g['demos']}: {g['rmse']:.3f} / {g['fusion_rmse']:.3f} / {g['baseline_rmse']:.3f}")
    if args.plot is not None:
        _plot(growth, args.plot)
    if args.json is not None:
        write_json(args.json, out)
    return 0


def _plot(growth: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import atomic_write_bytes

    n = [g["demos"] for g in growth]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(n, [g["rmse"] for g in growth], "o-", label="Skill.update: trajectory model (conditioned mean)")
    ax.plot(n, [g["fusion_rmse"] for g in growth], "^-", label="Skill.update: per-slice fusion")
    ax.plot(n, [g["baseline_rmse"] for g in growth], "s--", label="blended mean of the same demos")
    ax.set_xlabel("demonstrations")
    ax.set_ylabel("RMSE of the held-out 10th demo")
    ax.set_title("Letters A-M: reproduction as demonstrations arrive")
    ax.legend(fontsize=8)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())

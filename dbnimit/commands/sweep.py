"""``dbnimit sweep SPEC.yaml -o OUT``: a study of tasks × contexts × methods × settings, in parallel.

Writes into OUT: ``items.jsonl`` (the journal, one line per finished item: running the same command
again resumes where an interrupted run stopped), ``results.json`` (``results``: one record per item in
the sweep's fixed order), ``results.csv`` (the same rows), ``summary.csv`` and ``summary.png`` (the
plot metric's mean ± standard error per group). See docs/sweeps.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "sweep"
HELP = "Run a sweep file (tasks x contexts x methods x settings) on local processes or Ray; results as JSON, CSV, plot."

RESULTS = ("results.json", "results.csv", "summary.csv", "summary.png")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..sweep import add_parallel_arguments

    parser.add_argument("spec", type=Path, metavar="SPEC.yaml", help="sweep file (docs/sweeps.md)")
    parser.add_argument("-o", "--out", type=Path, required=True,
                        help="output folder; an earlier, interrupted run of the same sweep there is resumed")
    parser.add_argument("--restart", action="store_true",
                        help="discard the journal of an earlier run in OUT and compute every item again")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from ..fileio import check_output_dir
    from ..sweep import engine_name, journal_path, parallel_kwargs, run_items, write_csv, write_results
    from ..sweep import Journal
    from ..sweep.spec import learn_skills, load_spec, plan_items
    from ..sweep.study import context_item
    from ..sweep.table import plot_summary, summarise

    spec = load_spec(args.spec)
    out = check_output_dir(args.out, "-o", (), overwrite=True)
    journal = journal_path(out)
    if args.restart and journal.exists():
        journal.unlink()
    items, variants = plan_items(spec)
    done = Journal(journal).done(items) if journal.exists() else {}
    needed = [name for name in spec.tasks if any(i.params["task"] == name for i in items if i.index not in done)]
    shared = {"skills": learn_skills(spec, needed, progress=not args.quiet, **parallel_kwargs(args)),
              "variants": variants}
    if done:
        print(f"resuming: {len(done)} of {len(items)} items already in {journal}", flush=True)
    engine = engine_name(args.workers, args.ray)
    print(f"{len(items)} items on {engine}; journal {journal}", flush=True)
    records = run_items(context_item, items, shared, journal=journal, progress=not args.quiet, desc="sweep",
                        **parallel_kwargs(args))
    header = {"spec": spec.to_dict(), "engine": engine, "items": len(records)}
    write_results(out / "results.json", records, **header)
    write_csv(out / "results.csv", records)
    by = list(spec.plot_by)
    rows = summarise([{**r, "settings": _label(r.get("settings"))} for r in records], by, spec.plot_metric)
    write_csv(out / "summary.csv", rows)
    plot_summary(out / "summary.png", rows, by, spec.plot_metric, title=f"{args.spec.name}: {spec.plot_metric}")
    width = max(len(" / ".join(str(s[k]) for k in by)) for s in rows)
    for s in rows:
        print(f"{' / '.join(str(s[k]) for k in by):<{width}}  {spec.plot_metric} {s['mean']:.3f} ± {s['stderr']:.3f}"
              f"  (n={s['n']})")
    print(f"wrote {', '.join(str(out / name) for name in RESULTS)}")
    return 0


def _label(settings: dict | None) -> str:
    """A settings combination as a short label (``velocity_sigma=0.5``; ``defaults`` for none)."""
    return ", ".join(f"{k}={v}" for k, v in settings.items()) if settings else "defaults"

"""Run a sweep from Python: a small study of methods × a smoothness setting on a thesis task, in parallel.

The same sweep as ``dbnimit sweep study.yaml -o out``, through the library: a spec (a dict here, a YAML
file for the command), its items and shared data (skills learned once), the items run on local worker
processes (or ``ray="local"`` / a cluster address), then the summary table and its plot.
Workers are started with ``spawn``: keep the ``if __name__ == "__main__"`` guard in scripts like this.

    python examples/run_sweep.py --contexts 5 --workers 2 --out figures/
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _common import save_figure


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="whiteboard")
    parser.add_argument("--contexts", type=int, default=5)
    parser.add_argument("--methods", default="batch,greedy")
    parser.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    parser.add_argument("--ray", default=None, help="'local' or a Ray cluster address")
    parser.add_argument("--out", type=Path, default=Path("example-figures"))
    args = parser.parse_args(argv)

    from dbnimit.sweep import run_items, summarise, write_csv
    from dbnimit.sweep.spec import build, spec_from_dict
    from dbnimit.sweep.study import context_item
    from dbnimit.sweep.table import plot_summary

    spec = spec_from_dict({"tasks": [args.task], "contexts": args.contexts, "methods": args.methods.split(","),
                           "settings": {"velocity_sigma": [0.5, 1.0]}, "seed": 0}, source="run_sweep.py")
    items, shared = build(spec)
    records = run_items(context_item, items, shared, workers=args.workers, ray=args.ray,
                        journal=args.out / "sweep-items.jsonl")
    for r in records:
        r["settings"] = ", ".join(f"{k}={v}" for k, v in r["settings"].items())
    rows = summarise(records, ["method", "settings"], "success")
    write_csv(args.out / "sweep_summary.csv", rows)
    path = plot_summary(args.out / "sweep.png", rows, ["method", "settings"], "success",
                        title=f"{args.task}: success over {args.contexts} contexts")
    print(f"wrote {path}")
    for row in rows:
        print(f"{row['method']:>7} {row['settings']:<20} success {row['mean']:.2f} (n={row['n']})")
    return {"records": records, "rows": rows, "figure": path}


if __name__ == "__main__":
    main()

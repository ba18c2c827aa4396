"""``dbnimit demo [TASK]``: the whole chain on embedded defaults, with a progress bar per stage.

demonstrate (HAL in PyBullet) → render (camera frames at 5 fps) → perceive (ArUco markers) →
align → learn → reproduce (on Zora, in a context not seen in the demonstrations) → simulate
(PyBullet, success measured there). Writes constraint plots, a trajectory plot, the DBN figure,
a GIF of the reproduction, the skill, the plan, the scene and summary.json into --out.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demo"
HELP = "Run the whole chain (demonstrate, render, perceive, align, learn, reproduce, simulate) on one thesis task."

TASK_CHOICES = ("pick_and_place", "pouring", "whiteboard")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", nargs="?", default="pick_and_place", choices=TASK_CHOICES,
                        help="thesis task (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("dbnimit-demo"), help="output folder (default: %(default)s)")
    parser.add_argument("--method", default="batch", choices=("batch", "incremental", "greedy", "astar"),
                        help="inference method (default: %(default)s)")
    parser.add_argument("--demos", type=int, default=None, help="number of demonstrations (default: as in the thesis)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the demonstrations (default: %(default)s)")
    parser.add_argument("--no-render", action="store_true",
                        help="learn from the demonstrator's ground truth (skip rendering and perception)")
    parser.add_argument("--synthetic", action="store_true",
                        help="learn from synthetic task-space demonstrations instead of the HAL demonstrator")
    parser.add_argument("--demos-from", type=Path, default=None, metavar="FOLDER",
                        help="learn from the demonstrations in FOLDER (.npz, as written by dbnimit record)")
    parser.add_argument("--no-video", action="store_true", help="do not record the reproduction GIF")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def _print_summary(s: dict) -> None:
    print(f"\ndbnimit demo: {s['task']} with {s['method']} — {'SUCCESS' if s['success'] else 'FAILED'}")
    print(f"  demonstrations: {s['demonstrations']['count']} ({s['demonstrations']['source']})")
    for name, seconds in s["stages"].items():
        print(f"  {name:<12} {seconds:7.2f} s")
    print(f"  {'total':<12} {s['seconds_total']:7.2f} s")
    p = s["perception"]
    if p["position_error_mm_median"] is not None:
        print(f"  perception: effector {p['position_error_mm_median']:.1f} mm, {p['angle_error_deg_median']:.1f} deg, "
              f"joints {p['joint_error_deg_median']:.1f} deg (medians)")
    shown = {k: v for k, v in s["metrics"].items() if isinstance(v, (int, float, bool)) and not isinstance(v, list)}
    print("  measured: " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in shown.items()))
    if s.get("ground_truth") is not None:
        print(f"  learned from the ground truth instead (not timed): {'SUCCESS' if s['ground_truth']['success'] else 'FAILED'}")


def run(args: argparse.Namespace) -> int:
    from .. import pipeline

    result = pipeline.run(args.task, method=args.method, n_demos=args.demos, seed=args.seed,
                          render=not args.no_render, synthetic=args.synthetic, demos_from=args.demos_from,
                          video=not args.no_video, progress=not args.quiet)
    files = pipeline.write_outputs(result, args.out)
    _print_summary(pipeline.summary(result))
    print(f"  wrote {len(files)} files into {args.out.resolve()} (summary.json, reproduction.gif, dbn.png, ...)")
    return 0

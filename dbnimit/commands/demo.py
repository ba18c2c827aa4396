"""``dbnimit demo [TASK]``: the whole chain on embedded defaults, with a progress bar per stage.

demonstrate (HAL in PyBullet) → render (camera frames at 5 fps) → perceive (ArUco markers) →
align → learn → reproduce (on Zora, or the ``--robot`` named, in a context not seen in the demonstrations)
→ simulate (PyBullet, success measured there). Writes constraint plots, a trajectory plot, the DBN figure,
a GIF of the reproduction, the skill, the plan, the scene and summary.json into --out.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demo"
HELP = "Run the whole chain (demonstrate, render, perceive, align, learn, reproduce, simulate) on one task."

TASK_CHOICES = ("pick_and_place", "pouring", "whiteboard")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", nargs="?", default="pick_and_place",
                        help=f"a shipped task ({', '.join(TASK_CHOICES)}, ...) or a task file with a simulated scene and "
                             f"a demonstrator (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("dbnimit-demo"), help="output folder (default: %(default)s)")
    parser.add_argument("--robot", default=None, metavar="NAME",
                        help="robot to reproduce on: a profile name (zora, panda, xarm6; docs/robots.md) "
                             "(default: the task file's robot)")
    parser.add_argument("--method", default="batch", choices=("batch", "incremental", "greedy", "astar"),
                        help="inference method (default: %(default)s)")
    parser.add_argument("--demos", type=int, default=None, help="number of demonstrations (default: as in the thesis)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the demonstrations (default: 0)")
    parser.add_argument("--no-render", action="store_true",
                        help="learn from the demonstrator's ground truth (skip rendering and perception)")
    parser.add_argument("--synthetic", action="store_true",
                        help="learn from synthetic task-space demonstrations instead of the HAL demonstrator")
    parser.add_argument("--demos-from", type=Path, default=None, metavar="FOLDER",
                        help="learn from the demonstrations in FOLDER (.npz, as written by dbnimit record)")
    parser.add_argument("--order", default=None, metavar="A,B,...",
                        help="a task of sub-actions (lay_table): reproduce them in this order, checked against the "
                             "learned one (default: nearest piece first; docs/tasks.md)")
    parser.add_argument("--no-video", action="store_true", help="do not record the reproduction GIF")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the results an earlier run left in --out (default: refuse to mix them)")


DEMO_RESULTS = ("summary.json", "*.skill.npz", "plan.npz", "scene.yaml", "trajectory.png", "dbn.png",
                "reproduction.gif", "constraints/*.png", "order.json")
"""Files ``dbnimit demo`` writes (an earlier run's, of any task, are replaced only with --overwrite)."""
MAX_DEMOS = 200
"""Most demonstrations ``--demos`` asks for (the thesis recorded 2–8)."""


def check_options(args: argparse.Namespace) -> None:
    """Options that contradict each other or are out of range, before any work (ConfigError)."""
    from ..errors import ConfigError

    if args.demos_from is not None:
        ignored = [name for name, given in (("--demos", args.demos is not None), ("--synthetic", args.synthetic),
                                            ("--no-render", args.no_render), ("--seed", args.seed is not None))
                   if given]
        if ignored:
            raise ConfigError(f"--demos-from: expected no {', '.join(ignored)} beside it (the demonstrations come from "
                              f"{args.demos_from}; {', '.join(ignored)} would be ignored)")
    if args.synthetic and args.no_render:
        raise ConfigError("--synthetic: expected no --no-render beside it (synthetic demonstrations are never rendered)")
    from ..execution.contexts import task_of

    task = task_of(args.task)               # a shipped name or a task file, with what the simulator needs
    if task.demonstrator is None and args.demos_from is None and not args.synthetic:
        raise ConfigError(f"{task.source or task.name}: demonstrator: expected how to demonstrate the task "
                          f"(docs/demonstrator.md), or --demos-from FOLDER")
    if args.robot is not None:
        from ..robots import profile_names

        if args.robot not in profile_names():
            raise ConfigError(f"--robot: expected one of {', '.join(profile_names())} (a robot profile, docs/robots.md), "
                              f"got {args.robot!r}")
    if args.demos is not None and not 1 <= args.demos <= MAX_DEMOS:
        raise ConfigError(f"--demos: expected a number of demonstrations in [1, {MAX_DEMOS}], got {args.demos}")


def _print_summary(s: dict) -> None:
    robot = f" on {s['robot']}" if s.get("robot") else ""
    print(f"\ndbnimit demo: {s['task']}{robot} with {s['method']} — {'SUCCESS' if s['success'] else 'FAILED'}")
    print(f"  demonstrations: {s['demonstrations']['count']} ({s['demonstrations']['source']})")
    if s.get("plan", {}).get("verdict"):
        print(f"  plan: {s['plan']['verdict']}")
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


def _check_demos_from(task_name: str, folder: Path) -> None:
    """The --demos-from folder's demonstrations load, are in seconds and metres, and none is stale."""
    import sys

    from ..checks import check_demonstrations, stale_demonstrations
    from ..demonstration import load_demonstrations
    from ..task import Task

    demos = load_demonstrations(folder)
    check_demonstrations(Task.load(task_name), demos, sorted(folder.glob("*.npz")))
    stale = stale_demonstrations(folder)
    if stale:
        print(f"dbnimit demo: warning: {folder}: {len(stale)} of {len(demos)} demonstrations were not written with the "
              f"others ({', '.join(p.name for p in stale[:4])}); learning from all {len(demos)}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from .. import pipeline
    from ..fileio import check_output_dir, remove_results

    check_options(args)
    check_output_dir(args.out, "--out", DEMO_RESULTS, overwrite=args.overwrite)
    if args.demos_from is not None:
        _check_demos_from(args.task, args.demos_from)
    from ..execution.contexts import task_of

    if task_of(args.task).subactions is not None or args.order is not None:
        from ..subactions.demo_cli import run_subactions

        return run_subactions(args, DEMO_RESULTS)
    result = pipeline.run(args.task, method=args.method, n_demos=args.demos, seed=0 if args.seed is None else args.seed,
                          render=not args.no_render, synthetic=args.synthetic, demos_from=args.demos_from,
                          video=not args.no_video, progress=not args.quiet, robot=args.robot)
    remove_results(args.out, DEMO_RESULTS)
    files = pipeline.write_outputs(result, args.out)
    summary = pipeline.summary(result)
    _print_summary(summary)
    print(f"  wrote {len(files)} files into {args.out.resolve()} (summary.json, reproduction.gif, dbn.png, ...)")
    return 0 if summary["success"] else 1   # 1: the chain ran and the task failed (docs/errors.md)

"""``dbnimit simulate PLAN.npz --scene SCENE.yaml [--video out.gif]``: run a plan on the simulated robot.

The scene file names its task (a shipped name or a task file); the simulator builds that task's bodies
and measures its success predicates (docs/tasks.md). Exit code 0: success, 1: the task failed, 2: bad
input (a scene that does not fit the plan's task, a missing object, ...)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

NAME = "simulate"
HELP = "Execute a plan in PyBullet and measure the task's success: dbnimit simulate PLAN --scene S."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", type=Path, help="plan file written by dbnimit reproduce")
    parser.add_argument("--scene", type=Path, required=True, help="the scene YAML the plan was made for")
    parser.add_argument("--video", type=Path, default=None, help="write a video of the execution: .gif, or .mp4 with the extra dbnimit[video]")
    parser.add_argument("--json", type=Path, default=None, help="write the measured outcome as JSON")
    parser.add_argument("--gui", action="store_true", help="open PyBullet's window")


def tracking_summary(execution) -> dict:
    """How the executor followed the plan: the largest and the median tool deviation (m) and the largest joint lag
    (rad) from the checked straight joint path, and the executed duration (s) from the first to the last slice it
    passed (None where nothing was measured)."""
    import numpy as np

    def stat(values, f):
        values = None if values is None else np.asarray(values, float)
        return float(f(values)) if values is not None and np.isfinite(values).any() else None

    return {"tool_deviation_max_m": stat(execution.tool_deviation, np.nanmax),
            "tool_deviation_median_m": stat(execution.tool_deviation, np.nanmedian),
            "joint_lag_max_rad": stat(execution.joint_lag, np.nanmax),
            "executed_seconds": stat(execution.slice_times, lambda s: np.nanmax(s) - np.nanmin(s))}


def run(args: argparse.Namespace) -> int:
    from ..execution import evaluate, execute
    from ..execution.execute import default_camera
    from ..execution.scene_io import load_scene
    from ..fileio import write_json

    from .. import robots
    from ..checks import load_plan_checked
    from ..errors import ConfigError, SceneError
    from ..fileio import check_output_file

    if args.gui and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ConfigError("--gui: expected a display to open PyBullet's window in, but DISPLAY is not set "
                          "(PyBullet would exit without a word); run without --gui")
    if args.video is not None:
        from ..sim.video import VIDEO_SUFFIXES, mp4_available

        if args.video.suffix.lower() not in VIDEO_SUFFIXES:
            raise ConfigError(f"{args.video}: --video: expected a path ending in .gif or .mp4, "
                              f"got {args.video.suffix or 'no extension'}")
        if args.video.suffix.lower() == ".mp4" and not mp4_available():
            raise ConfigError(f"{args.video}: --video: MP4 needs pip install 'dbnimit[video]' (imageio, imageio-ffmpeg)")
        check_output_file(args.video, "--video")
    if args.json is not None:
        check_output_file(args.json, "--json")
    context, _ = load_scene(args.scene)      # every body of its task placed, no unknown object (SceneError)
    robot = str(load_plan_checked(args.plan).extras.get("robot", context.spec.robot))   # the plan's robot
    plan = load_plan_checked(args.plan, robots.load(robot))
    planned_for = plan.extras.get("task")
    if isinstance(planned_for, str) and planned_for != context.task:
        raise SceneError(f"{args.scene}: task: expected {planned_for!r} (the task the plan {args.plan} was made for), "
                         f"got {context.task!r}")
    camera = default_camera(context) if args.video else None
    execution = execute(plan, context, camera=camera, gui=args.gui, robot=robot)
    outcome = evaluate(execution)
    if args.video:
        from ..sim import save_video

        save_video(execution.frames, args.video, fps=12)
    shown = {k: v for k, v in outcome.metrics.items() if isinstance(v, (int, float, bool))}
    print(f"dbnimit simulate: {context.task} {'SUCCESS' if outcome.success else 'FAILED'}; "
          + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in shown.items())
          + "".join(f"; failed {f['predicate']}: {f['what']}" for f in outcome.failures()))   # what did not hold
    if plan.extras.get("verdict"):
        print(f"  the plan said: {plan.extras['verdict']}")
    tracking = tracking_summary(execution)
    print("  tracking: " + ", ".join(f"{k}={v:.3g}" for k, v in tracking.items() if v is not None))
    if args.json:
        write_json(args.json, {"task": context.task, "success": outcome.success, "failed": outcome.failures(),
                               "metrics": {k: v for k, v in outcome.metrics.items()},
                               "tracking": tracking,
                               "plan_success": {k: bool(v) for k, v in plan.success.items()},
                               "plan_verdict": plan.extras.get("verdict")})
    return 0 if outcome.success else 1

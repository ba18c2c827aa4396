"""``dbnimit demonstrate TASK -o FOLDER``: demonstrations by the task file's demonstrator: HAL scripted (the
thesis tasks; ground truth or, with --images, perceived from rendered frames) or the tool along the file's
keyframes (any task; docs/demonstrator.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demonstrate"
HELP = ("Generate demonstrations of a task (a shipped name or a task file) by its demonstrator: the simulated "
        "human arm HAL for the thesis tasks (--images renders camera frames and saves what perception recovers "
        "from them), the task file's keyframes for any other.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", help="a shipped task (pick_and_place, pouring, whiteboard) or a task file (.yaml) "
                                     "with a demonstrator section")
    parser.add_argument("-o", "--out", type=Path, required=True, help="folder the demonstrations are written to")
    parser.add_argument("--demos", type=int, default=None,
                        help="number of demonstrations (default: the task file's demonstrator.demos; the thesis's 8 / 4 / 2)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the scene and motion variation (default: 0)")
    parser.add_argument("--images", action="store_true",
                        help="render camera frames, write them (OUT/recordings/NAME: PNGs, camera.yaml, markers.yaml), save the "
                             "perceived demonstrations in OUT (ground truth in OUT/truth)")
    parser.add_argument("--fps", type=float, default=None, help="camera frame rate with --images (default: 5)")
    parser.add_argument("--resolution", type=str, default=None, help="camera WIDTHxHEIGHT with --images (default: 480x360)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the demonstrations an earlier run left in OUT (default: refuse to mix them)")


MAX_DEMOS = 200
"""Most demonstrations one call generates (the thesis recorded 2–8)."""
DEMONSTRATE_RESULTS = ("*.npz", "demonstrations.json", "truth/*.npz", "truth/demonstrations.json",
                       "recordings/*/frames/*.png", "recordings/*/camera.yaml", "recordings/*/markers.yaml")
"""Files ``dbnimit demonstrate`` writes (an earlier run's are replaced only with --overwrite)."""


def check_options(args: argparse.Namespace) -> None:
    """Bounds of the numeric options, before any work (ConfigError naming the option)."""
    from ..errors import ConfigError

    if args.demos is not None and not 1 <= args.demos <= MAX_DEMOS:
        raise ConfigError(f"--demos: expected a number of demonstrations in [1, {MAX_DEMOS}], got {args.demos}")
    if args.fps is not None and not 0 < args.fps <= 120:
        raise ConfigError(f"--fps: expected a frame rate in (0, 120] per second, got {args.fps}")
    if (args.fps is not None or args.resolution is not None) and not args.images:
        raise ConfigError("--fps/--resolution: expected --images as well (they set the camera that renders the frames)")


def run(args: argparse.Namespace) -> int:
    from ..demonstration import save_demonstrations
    from ..demonstrator import DEFAULT_FPS, default_camera, demonstrate
    from ..errors import ConfigError

    from ..fileio import check_output_dir, remove_results
    from ..demonstrator.tasks import demonstrator_of

    check_options(args)
    task, spec = demonstrator_of(args.task)        # ConfigError naming the file and key before any work
    if args.images and spec.script is None:
        raise ConfigError(f"--images: task {task.name!r} is demonstrated by keyframes in the tool's task space "
                          f"(no HAL body to render); run without --images")
    check_output_dir(args.out, "-o", DEMONSTRATE_RESULTS, overwrite=args.overwrite)
    camera = None
    if args.resolution is not None:
        try:
            width, height = (int(v) for v in args.resolution.lower().split("x"))
        except ValueError:
            raise ConfigError(f"--resolution: expected WIDTHxHEIGHT such as 480x360, got {args.resolution!r}") from None
        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise ConfigError(f"--resolution: expected a width and height in [16, 4096] pixels, got {args.resolution!r}")
        camera = default_camera(task, width, height)
    fps = DEFAULT_FPS if args.fps is None else args.fps
    runs = demonstrate(task, n_demos=args.demos, seed=args.seed, render=args.images, camera=camera, fps=fps)
    remove_results(args.out, DEMONSTRATE_RESULTS)
    if not args.images:
        paths = save_demonstrations(args.out, [r.truth for r in runs])
        print(f"dbnimit demonstrate: {len(paths)} ground-truth demonstrations of {task.name} in {args.out.resolve()}")
        return 0
    from ..demonstrator import perceive, perception_error
    from ..demonstrator.files import write_run_files

    perceived = []
    for r in runs:
        demo = perceive(r)
        err = perception_error(r, demo)
        print(f"{r.name}: {len(r.frames)} frames, effector error {err['position_error_mm_median']:.1f} mm / "
              f"{err['angle_error_deg_median']:.1f} deg, joints {err['joint_error_deg_median']:.1f} deg (medians)")
        write_run_files(r, args.out / "recordings" / r.name)
        perceived.append(demo)
    save_demonstrations(args.out, perceived)
    save_demonstrations(args.out / "truth", [r.truth for r in runs])
    print(f"dbnimit demonstrate: {len(perceived)} perceived demonstrations of {task.name} in {args.out.resolve()} "
          f"(ground truth in truth/, frames and calibration in recordings/)")
    return 0

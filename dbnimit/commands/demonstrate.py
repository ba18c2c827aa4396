"""``dbnimit demonstrate TASK -o FOLDER``: synthetic demonstrations by HAL (ground truth or perceived)."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demonstrate"
HELP = ("Generate demonstrations of a thesis task (pick_and_place, pouring, whiteboard) by the simulated "
        "human arm HAL; --images renders camera frames and saves what perception recovers from them.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..demonstrator import TASKS

    parser.add_argument("task", choices=sorted(TASKS), help="which task to demonstrate")
    parser.add_argument("-o", "--out", type=Path, required=True, help="folder the demonstrations are written to")
    parser.add_argument("--demos", type=int, default=None, help="number of demonstrations (default: the thesis's 8 / 4 / 2)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the scene and motion variation (default: 0)")
    parser.add_argument("--images", action="store_true",
                        help="render camera frames, write them (OUT/recordings/NAME: PNGs, camera.yaml, markers.yaml), save the "
                             "perceived demonstrations in OUT (ground truth in OUT/truth)")
    parser.add_argument("--fps", type=float, default=None, help="camera frame rate with --images (default: 5)")
    parser.add_argument("--resolution", type=str, default=None, help="camera WIDTHxHEIGHT with --images (default: 480x360)")


def run(args: argparse.Namespace) -> int:
    from ..demonstration import save_demonstrations
    from ..demonstrator import DEFAULT_FPS, default_camera, demonstrate
    from ..errors import ConfigError

    camera = None
    if args.resolution is not None:
        try:
            width, height = (int(v) for v in args.resolution.lower().split("x"))
        except ValueError:
            raise ConfigError(f"--resolution: expected WIDTHxHEIGHT such as 480x360, got {args.resolution!r}") from None
        camera = default_camera(args.task, width, height)
    fps = DEFAULT_FPS if args.fps is None else args.fps
    runs = demonstrate(args.task, n_demos=args.demos, seed=args.seed, render=args.images, camera=camera, fps=fps)
    if not args.images:
        paths = save_demonstrations(args.out, [r.truth for r in runs])
        print(f"dbnimit demonstrate: {len(paths)} ground-truth demonstrations of {args.task} in {args.out.resolve()}")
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
    print(f"dbnimit demonstrate: {len(perceived)} perceived demonstrations of {args.task} in {args.out.resolve()} "
          f"(ground truth in truth/, frames and calibration in recordings/)")
    return 0

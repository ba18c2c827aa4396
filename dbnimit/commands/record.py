"""``dbnimit record``: demonstrations from camera images of ArUco markers (thesis §4.1)."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "record"
HELP = "Turn folders of images or videos of ArUco markers into demonstrations (effector, objects, HAL joints)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sources", nargs="*", type=Path, metavar="IMAGES_OR_VIDEO",
                        help="a folder of images (sorted by name) or a video file; one demonstration each")
    parser.add_argument("--camera", type=int, default=None, metavar="N",
                        help="record one demonstration live from camera N (0: the first) instead, with a marker "
                             "overlay window where a display exists (q stops); see docs/perception.md")
    parser.add_argument("--seconds", type=float, default=None,
                        help="with --camera: stop after this many seconds (needed when no window can open)")
    parser.add_argument("--intrinsics", type=Path, required=True,
                        help="camera YAML: fx, fy, cx, cy, width, height, dist, optional world_T_camera")
    parser.add_argument("--markers", type=Path, required=True,
                        help="marker map YAML: dictionary, marker_length, compounds, effector, optional arm")
    parser.add_argument("-o", "--out", type=Path, required=True, help="folder the demonstrations are written to")
    parser.add_argument("--fps", type=float, default=None,
                        help="frame rate of image folders (default 5, as in the thesis) or override of a video's")
    parser.add_argument("--filter-only", action="store_true",
                        help="causal Kalman filter only (default: filter + RTS smoother)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the demonstrations an earlier run left in OUT (default: refuse to mix them)")
    parser.add_argument("--weighting", choices=("noise", "visibility"), default="noise",
                        help="fusion weights of a compound's markers (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    from ..demonstration import save_demonstrations
    from ..perception.camera_model import load_camera
    from ..perception.marker_map import load_marker_map
    from ..perception.record import record
    from ..perception.tracking import TrackerSettings

    from ..errors import ConfigError
    from ..fileio import check_output_dir, remove_results

    results = ("*.npz", "demonstrations.json")
    check_output_dir(args.out, "-o", results, overwrite=args.overwrite)
    if args.fps is not None and not 0 < args.fps <= 1000:
        raise ConfigError(f"--fps: expected a frame rate in (0, 1000] per second, got {args.fps}")
    if (args.camera is None) == (not args.sources):
        raise ConfigError("IMAGES_OR_VIDEO / --camera: expected folders or videos, or --camera N, not both or neither")
    for src in args.sources:
        if not src.exists():
            raise ConfigError(f"{src}: IMAGES_OR_VIDEO: expected a folder of images or a video file, not found")
    intrinsics, world_T_camera = load_camera(args.intrinsics)
    marker_map = load_marker_map(args.markers)
    tracker = TrackerSettings(smooth=not args.filter_only)
    if args.camera is not None:
        from ..perception.camera_capture import record_camera

        recordings = [record_camera(args.camera, intrinsics, marker_map, world_T_camera, seconds=args.seconds,
                                    fps=args.fps, tracker=tracker, weighting=args.weighting)]
    else:
        recordings = [record(src, intrinsics, marker_map, world_T_camera, fps=args.fps, tracker=tracker,
                             weighting=args.weighting) for src in args.sources]
    remove_results(args.out, results)
    paths = save_demonstrations(args.out, [r.demonstration for r in recordings])
    for rec, path in zip(recordings, paths):
        seen = ", ".join(f"{n} {100 * f:.0f}%" for n, f in rec.seen_fraction().items())
        print(f"{path}: {rec.demonstration.length} frames; seen: {seen}")
        unseen = rec.demonstration.metadata.get("unseen_objects")
        if unseen:
            print(f"  warning: objects never detected (left out): {', '.join(unseen)}")
    return 0

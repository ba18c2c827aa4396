"""``dbnimit record``: demonstrations from camera images of ArUco markers (thesis §4.1).

Each source's demonstration is named by its folder path below the sources' common folder (without a
trailing ``frames`` folder), so ``recordings/a/frames`` and ``recordings/b/frames`` — what ``dbnimit
demonstrate --images`` writes — become ``a`` and ``b``. The grasp signal is inferred from the motion:
the object that is carried (moved from where it rested at the start and at the end) is held from the
middle of the hand's dwell before the lift to the middle of its dwell after the set-down
(:func:`dbnimit.demonstrator.perceive.grasp_from_motion`); ``--no-grasp`` leaves it out.

Every source also writes ``NAME.poses.json``: each compound's pose and σ per frame. A marker map without an
``effector`` (a board and single markers, say) or a single photo gives that file alone (a demonstration needs
an effector and two frames)."""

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
    motion = parser.add_mutually_exclusive_group()
    motion.add_argument("--stills", action="store_const", dest="motion", const="stills",
                        help="the images are independent photos: estimate each on its own (default: decided from "
                             "the frames; photos that do not form a motion are stills)")
    motion.add_argument("--video", action="store_const", dest="motion", const="video",
                        help="the frames are one motion: track every body over time (jumps are reported)")
    parser.set_defaults(motion="auto")
    parser.add_argument("--no-grasp", action="store_true",
                        help="do not infer the grasp signal from the carried object's motion (default: infer it)")


def source_names(sources: list[Path]) -> list[str]:
    """One demonstration name per source: its path below the sources' common folder, a trailing ``frames``
    folder left out, parts joined by ``_`` (a single source: its folder's name)."""
    import os
    import re

    paths = [Path(os.path.abspath(s)) for s in sources]
    trimmed = [p.parent if p.name == "frames" and p.parent != p else p for p in paths]
    trimmed = [p.with_suffix("") if p.is_file() or p.suffix.lower() in (".mp4", ".avi", ".mov", ".mkv") else p
               for p in trimmed]
    if len(trimmed) == 1:
        parts = [[trimmed[0].name]]
    else:
        common = Path(os.path.commonpath([str(p) for p in trimmed]))
        parts = [list(p.relative_to(common).parts) or [p.name] for p in trimmed]
    return [re.sub(r"[^A-Za-z0-9_.\-]", "_", "_".join(x)) or "demo" for x in parts]


HELD_DISTANCE = 0.25
"""m: the most a carried object's median distance from the hand may be while held (a misperceived object that
jumps across the scene is farther)."""


def infer_grasp(demo):
    """``demo`` with a grasp signal inferred from its carried object: of the objects that move, the one that
    stays nearest the hand while it is away from its resting places (None: none was carried, or the
    demonstration has a grasp already)."""
    from dataclasses import replace

    import numpy as np

    from ..demonstrator.perceive import MOVED, grasp_from_motion

    if demo.grasp is not None:
        return None
    best = None
    for name, tr in demo.objects.items():
        if tr.position.ndim != 2 or np.max(np.linalg.norm(tr.position - tr.position[0], axis=1)) <= MOVED:
            continue
        grasp = grasp_from_motion(demo.effector.position, tr.position)
        if not grasp.any():
            continue
        held = float(np.median(np.linalg.norm(demo.effector.position - tr.position, axis=1)[grasp > 0]))
        if held <= HELD_DISTANCE and (best is None or held < best[0]):
            best = (held, name, grasp)
    if best is None:
        return None
    return replace(demo, grasp=best[2], metadata={**demo.metadata, "grasp": f"inferred from carrying {best[1]}"})


def run(args: argparse.Namespace) -> int:
    from ..demonstration import save_demonstrations
    from ..perception.camera_model import load_camera, load_corner_noise, load_ink_spread
    from ..perception.marker_map import load_marker_map
    from ..perception.record import record
    from ..perception.tracking import TrackerSettings

    from ..errors import ConfigError
    from ..fileio import check_output_dir, remove_results, write_json

    results = ("*.npz", "demonstrations.json", "*.poses.json")
    check_output_dir(args.out, "-o", results, overwrite=args.overwrite)
    if args.fps is not None and not 0 < args.fps <= 1000:
        raise ConfigError(f"--fps: expected a frame rate in (0, 1000] per second, got {args.fps}")
    if (args.camera is None) == (not args.sources):
        raise ConfigError("IMAGES_OR_VIDEO / --camera: expected folders or videos, or --camera N, not both or neither")
    for src in args.sources:
        if not src.exists():
            raise ConfigError(f"{src}: IMAGES_OR_VIDEO: expected a folder of images or a video file, not found")
    names = source_names(list(args.sources)) if args.sources else []
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise ConfigError(f"IMAGES_OR_VIDEO: expected sources that name distinct demonstrations, {duplicated} "
                          f"repeated (a source given twice?)")
    intrinsics, world_T_camera = load_camera(args.intrinsics)
    spread = load_ink_spread(args.intrinsics)
    noise = load_corner_noise(args.intrinsics)
    marker_map = load_marker_map(args.markers)
    tracker = TrackerSettings(smooth=not args.filter_only)
    if args.camera is not None:
        from ..perception.camera_capture import record_camera

        recordings = [record_camera(args.camera, intrinsics, marker_map, world_T_camera, seconds=args.seconds,
                                    fps=args.fps, tracker=tracker, weighting=args.weighting, motion=args.motion,
                                    ink_spread=spread, noise=noise)]
    else:
        recordings = [record(src, intrinsics, marker_map, world_T_camera, fps=args.fps, tracker=tracker,
                             weighting=args.weighting, name=name, motion=args.motion, ink_spread=spread,
                             noise=noise)
                      for src, name in zip(args.sources, names)]
    names = names or ["camera"]
    demos = [r.demonstration for r in recordings]
    # stills are no motion: nothing is carried between them
    inferred = [None if d is None or args.no_grasp or r.motion == "stills" else infer_grasp(d)
                for r, d in zip(recordings, demos)]
    demos = [i if i is not None else d for d, i in zip(demos, inferred)]
    remove_results(args.out, results)
    made = [d for d in demos if d is not None]
    paths = iter(save_demonstrations(args.out, made) if made else [])
    for rec, demo, name in zip(recordings, demos, names):
        poses = write_json(args.out / f"{name}.poses.json", {"format": "dbnimit.poses", "format_version": 1,
                                                              "name": name, **rec.poses()})
        seen = ", ".join(f"{n} {100 * f:.0f}%" for n, f in rec.seen_fraction().items())
        if demo is None:
            why = "the marker map names no effector" if marker_map.effector is None else "a single frame"
            print(f"{poses}: {len(rec.t)} frame{'s' if len(rec.t) != 1 else ''}; seen: {seen} (poses only: {why})")
        else:
            print(f"{next(paths)}: {demo.length} frames; seen: {seen}; poses: {poses.name}")
        if rec.motion == "stills" and len(rec.t) > 1:
            print("  stills: every frame estimated on its own" + (" (chosen: the frames do not form a motion)"
                                                                   if args.motion == "auto" else ""))
        for body, jumps in rec.jumps.items():
            for j in jumps:
                print(f"  warning: {body} jumped at {j['label']} ({1e3 * j['position_m']:.0f} mm, "
                      f"{j['angle_deg']:.0f} deg beyond the motion model): its track restarts there")
        for body, frames in rec.ambiguous.items():
            shown = ", ".join(frames[:5]) + (f" and {len(frames) - 5} more" if len(frames) > 5 else "")
            print(f"  warning: {body} seen by one marker whose two poses its corners cannot tell apart in {shown}: "
                  "marked ambiguous in the poses file, with the other pose beside it (add a marker, or film it)")
        if rec.camera is not None and rec.camera.moved:
            how = (f"the world is {rec.camera.static[0]}'s frame" if rec.camera.declared
                   else f"{', '.join(rec.camera.static)} stayed rigid with one another")
            print(f"  camera motion taken out ({how}); those bodies rest")
        if demo is None:
            continue
        unseen = demo.metadata.get("unseen_objects")
        if unseen:
            print(f"  warning: objects never detected (left out): {', '.join(unseen)}")
        if demo.grasp is not None:
            print(f"  grasp: {demo.metadata.get('grasp', 'recorded')}, closed {100 * float(demo.grasp.mean()):.0f}% of the time")
        elif not args.no_grasp and rec.motion != "stills":
            print("  grasp: none (no object was carried); a task with a graspable object learned from it never grasps")
    return 0

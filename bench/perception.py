"""``dbnimit bench perception``: marker pose error vs distance/angle, the noise-model fit, HAL joint angles.

1. Single markers (5 cm, DICT_4X4_50) rendered by :mod:`dbnimit.perception.synthetic` into
   640x480 images (f = 554 px, 60 deg horizontal field of view, grey-level noise sigma 2) at
   known poses: distance along a random ray within 15 deg of the optical axis, viewing angle
   (marker normal vs marker->camera ray) about a random tilt axis, random in-plane rotation.
   Reported per (distance, angle): detection rate, median position error (mm) and rotation
   error (deg); the constants of :class:`MarkerNoiseModel` are fitted to all samples.
2. A synthetic HAL arm sequence (upper arm, forearm and hand box compounds with 4-5 markers
   each, the geometry of ``dbnimit.robots.load("hal")``) rendered at 5 fps; joint-angle and
   effector errors of per-frame estimates and of the tracker (filter, smoother) with 0 %, 30 %
   and 50 % of frames dropped (whole images removed: that many frames chosen at random, the first kept); the
   ratio of the smoothed joint error with 30 % dropped to the clean one (issue 11: at most 1.5); the smoother
   with and without the flip-branch choice (dbnimit.perception.flips), and the orientation flips of
   the tracked compounds (> 10° jumps where the truth turns < 2°).
3. Real-camera effects (bench/_perception_effects.py): per effect (lens distortion, blur, noise, ink spread,
   hand-held motion) a ChArUco board calibrated and perceived; ``record`` on stills and on a hand-held video.
4. ``--photos FOLDER``: real photographs of a printed board instead (bench/_perception_photos.py).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from dbnimit.fileio import write_json
from dbnimit.perception.camera_model import CameraIntrinsics, MarkerNoiseModel, fit_noise_model
from dbnimit.perception.compounds import observe_compound
from dbnimit.perception.flips import orientation_flips
from dbnimit.perception.hal_joints import hal_joint_angles
from dbnimit.perception.marker_map import MarkerMap
from dbnimit.perception.markers import MarkerDetector, get_dictionary
from dbnimit.perception.synthetic import hal_compound_poses, look_at, render_compounds, render_markers
from dbnimit.perception.tracking import TrackerSettings, track_observations

NAME = "perception"
HELP = "Marker pose error vs distance/angle, noise-model fit, HAL joint-angle and dropped-frame tracking errors."

FORMAT_VERSION = 1
INTRINSICS = CameraIntrinsics(fx=554.0, fy=554.0, cx=319.5, cy=239.5, width=640, height=480)
MARKER_LENGTH = 0.05
PIXEL_NOISE = 2.0
DISTANCES = (0.3, 0.5, 0.75, 1.0, 1.5)
ANGLES_DEG = (0.0, 20.0, 40.0, 60.0, 75.0)
HAL_MAP = {
    "dictionary": "DICT_4X4_50",
    "marker_length": MARKER_LENGTH,
    "compounds": {
        "upper": {"box": {"half_extents": [0.04, 0.04, 0.04], "faces": {"+y": 0, "-y": 1, "+z": 2, "-z": 3}}},
        "fore": {"box": {"half_extents": [0.04, 0.04, 0.04], "faces": {"+y": 4, "-y": 5, "+z": 6, "-z": 7}}},
        "hand": {"box": {"half_extents": [0.04, 0.04, 0.04],
                         "faces": {"+y": 8, "-y": 9, "+z": 10, "-z": 11, "+x": 12}}},
    },
    "effector": "hand",
    "arm": {"upper_arm": "upper", "forearm": "fore"},
}


def random_marker_pose(distance: float, angle: float, rng: np.random.Generator) -> np.ndarray:
    """camera_T_marker at ``distance`` on a random near-axis ray, seen at viewing angle ``angle`` (rad)."""
    off = np.radians(15.0) * np.sqrt(rng.random())
    phi = rng.uniform(0, 2 * np.pi)
    ray = np.array([np.sin(off) * np.cos(phi), np.sin(off) * np.sin(phi), np.cos(off)])
    # facing the camera: marker z = -ray; then tilt about a random axis perpendicular to the ray
    facing = Rotation.align_vectors([-ray], [[0.0, 0.0, 1.0]])[0]
    tilt_axis = np.cross(ray, rng.normal(size=3))
    tilt = Rotation.from_rotvec(angle * tilt_axis / np.linalg.norm(tilt_axis))
    spin = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi))
    T = np.eye(4)
    T[:3, :3] = (tilt * facing * spin).as_matrix()
    T[:3, 3] = distance * ray
    return T


def marker_error_sweep(samples: int, rng: np.random.Generator) -> dict:
    """Render single markers over the distance x angle grid; return per-sample arrays and per-bin medians."""
    dictionary = get_dictionary("DICT_4X4_50")
    detector = MarkerDetector(dictionary, INTRINSICS, MARKER_LENGTH)
    rows, bins = [], []
    for d in DISTANCES:
        for a_deg in ANGLES_DEG:
            pos_err, rot_err = [], []
            for _ in range(samples):
                T = random_marker_pose(d, np.radians(a_deg), rng)
                image = render_markers(INTRINSICS, [T], [7], dictionary, MARKER_LENGTH, noise_std=PIXEL_NOISE, rng=rng)
                found = [m for m in detector.detect(image) if m.marker_id == 7]
                if not found:
                    continue
                est = found[0].camera_T_marker
                pe = float(np.linalg.norm(est[:3, 3] - T[:3, 3]))
                re = float((Rotation.from_matrix(est[:3, :3]).inv() * Rotation.from_matrix(T[:3, :3])).magnitude())
                pos_err.append(pe)
                rot_err.append(re)
                rows.append((d, np.cos(np.radians(a_deg)), pe, re))
            bins.append({"distance": d, "angle_deg": a_deg, "detected": len(pos_err) / samples,
                         "position_mm_median": 1e3 * float(np.median(pos_err)) if pos_err else None,
                         "rotation_deg_median": float(np.degrees(np.median(rot_err))) if rot_err else None})
    return {"samples": np.array(rows), "bins": bins}


def hal_joint_trajectory(T: int) -> np.ndarray:
    """A smooth reaching-like HAL motion (T, 6) in rad, within the ranges a seated person uses."""
    s = np.linspace(0.0, 1.0, T)
    return np.column_stack([0.5 * np.sin(2 * np.pi * s), 0.3 * s - 0.1, 0.6 * np.sin(np.pi * s),
                            1.0 * s, 0.3 * np.sin(2 * np.pi * s), 0.4 * s - 0.6])


DROPS = (0.0, 0.3, 0.5)
"""Fractions of the HAL sequence's frames dropped."""


def hal_study(frames: int, fps: float, rng: np.random.Generator, drops: tuple[float, ...] = DROPS) -> dict:
    """Render the HAL sequence once, then compare per-frame, filtered and smoothed estimates under frame drops."""
    marker_map = MarkerMap.from_dict(HAL_MAP, "bench perception")
    q_true = hal_joint_trajectory(frames)
    t = np.arange(frames) / fps
    world_T_shoulder = np.eye(4)
    world_T_shoulder[:3, 3] = [0.0, 0.0, 1.05]
    poses = hal_compound_poses(q_true, world_T_shoulder)
    by_compound = {"upper": poses["upper_arm"], "fore": poses["forearm"], "hand": poses["hand"]}
    world_T_camera = look_at([0.35, -1.0, 1.15], [0.35, 0.0, 1.0])
    detector = MarkerDetector(marker_map.dictionary, INTRINSICS, None, marker_map.marker_lengths)
    noise = MarkerNoiseModel()
    obs = {name: [] for name in marker_map.compounds}
    for k in range(frames):
        placed = [(marker_map.compounds[n], by_compound[n][k]) for n in marker_map.compounds]
        image = render_compounds(INTRINSICS, world_T_camera, placed, marker_map.dictionary,
                                 noise_std=PIXEL_NOISE, rng=rng)
        detections = detector.detect(image, world_T_camera)
        for n, compound in marker_map.compounds.items():
            obs[n].append(observe_compound(compound, detections, noise, intrinsics=INTRINSICS))
    both = np.array([u is not None and f is not None for u, f in zip(obs["upper"], obs["fore"])])
    raw_q = hal_joint_angles(np.array([o.quat for o, b in zip(obs["upper"], both) if b]),
                             np.array([o.quat for o, b in zip(obs["fore"], both) if b]), unwrap=False)
    raw_hand = np.array([np.linalg.norm(o.position - by_compound["hand"][k, :3, 3])
                         for k, o in enumerate(obs["hand"]) if o is not None])
    result = {"frames": frames, "fps": fps,
              "seen_fraction": {n: float(np.mean([o is not None for o in v])) for n, v in obs.items()},
              "per_frame": {"joint_deg_mean": float(np.degrees(_angle_error(raw_q, q_true[both]).mean())),
                            "effector_mm_mean": 1e3 * float(raw_hand.mean())},
              "tracked": []}
    for drop in drops:
        keep = np.ones(frames, bool)
        keep[1 + rng.choice(frames - 1, int(round(drop * frames)), replace=False)] = False
        dropped = {n: [o if kept else None for o, kept in zip(v, keep)] for n, v in obs.items()}
        for smooth, resolve in ((False, False), (True, False), (True, True)):
            settings = TrackerSettings(smooth=smooth, resolve_flips=resolve)
            tracks = {n: track_observations(t, v, settings) for n, v in dropped.items()}
            q_est = hal_joint_angles(tracks["upper"].quat, tracks["fore"].quat)
            err_q = np.degrees(_angle_error(q_est, q_true))
            err_e = 1e3 * np.linalg.norm(tracks["hand"].position - by_compound["hand"][:, :3, 3], axis=1)
            flips = sum(orientation_flips(tracks[n].quat, Rotation.from_matrix(by_compound[n][:, :3, :3]).as_quat())
                        for n in tracks)
            result["tracked"].append({
                "dropped": drop, "dropped_actual": float(1 - keep.mean()), "smoother": smooth,
                "resolve_flips": resolve, "orientation_flips": int(flips),
                "joint_deg_mean": float(err_q.mean()), "joint_deg_dropped_frames": float(err_q[~keep].mean()) if (~keep).any() else None,
                "effector_mm_mean": float(err_e.mean()),
                "effector_mm_dropped_frames": float(err_e[~keep].mean()) if (~keep).any() else None})
    smoothed = {r["dropped"]: r["joint_deg_mean"] for r in result["tracked"] if r["smoother"] and r["resolve_flips"]}
    if 0.0 in smoothed and 0.3 in smoothed:
        result["joint_ratio_30_to_clean"] = smoothed[0.3] / smoothed[0.0]
    return result


def _angle_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mean absolute wrapped angle difference per frame."""
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi).mean(axis=1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--samples", type=int, default=20, help="markers per (distance, angle) bin (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=60, help="frames of the HAL sequence (default: %(default)s)")
    parser.add_argument("--fps", type=float, default=5.0, help="frame rate of the HAL sequence (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--effect-views", type=int, default=8,
                        help="real-camera effects: board views per effect, for calibration and for poses each "
                             "(0: skip the effects; default: %(default)s)")
    parser.add_argument("--effect-calibrations", type=int, default=3,
                        help="real-camera effects: calibrations per effect, each from its own views, each followed by "
                             "--effect-views perceived views (default: %(default)s)")
    parser.add_argument("--photos", type=Path, action="append", default=None, metavar="FOLDER",
                        help="real photos of a printed board instead of the synthetic studies: dbnimit's calibration "
                             "against OpenCV's on them and, for a ChArUco board, the board's and the markers' poses "
                             "(FOLDER/board.yaml declares the board; repeatable)")
    parser.add_argument("--photos-board", type=Path, default=None, metavar="FILE",
                        help="the board declaration for --photos (default: FOLDER/board.yaml)")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON here")


def run(args: argparse.Namespace) -> int:
    if args.photos:
        from ._perception_photos import photos_study, print_photos, to_json

        studies = [photos_study(folder, args.photos_board) for folder in args.photos]
        for study in studies:
            print_photos(study)
        if args.out is not None:
            write_json(args.out, {"format_version": FORMAT_VERSION, "benchmark": NAME,
                                  "photos": [to_json(s) for s in studies]})
        return 0
    rng = np.random.default_rng(args.seed)
    sweep = marker_error_sweep(args.samples, rng)
    s = sweep["samples"]
    fitted = fit_noise_model(s[:, 0], s[:, 1], s[:, 2], s[:, 3], MARKER_LENGTH)
    print("| distance (m) | angle (deg) | detected | position error median (mm) | rotation error median (deg) |")
    print("|---|---|---|---|---|")
    for b in sweep["bins"]:
        pe = "-" if b["position_mm_median"] is None else f"{b['position_mm_median']:.1f}"
        re = "-" if b["rotation_deg_median"] is None else f"{b['rotation_deg_median']:.2f}"
        print(f"| {b['distance']} | {b['angle_deg']:.0f} | {100 * b['detected']:.0f} % | {pe} | {re} |")
    print(f"\nfitted noise model (per-axis sigma = (a + b (d/L)^2) / max(cos, {fitted.cos_min})):")
    print(f"  position_a = {fitted.position_a:.3g} m, position_b = {fitted.position_b:.3g} m, "
          f"rotation_a = {fitted.rotation_a:.3g} rad, rotation_b = {fitted.rotation_b:.3g} rad")
    hal = hal_study(args.frames, args.fps, rng)
    print(f"\nHAL sequence: {hal['frames']} frames at {hal['fps']} fps; seen: {hal['seen_fraction']}")
    print(f"per-frame estimates: joint error {hal['per_frame']['joint_deg_mean']:.2f} deg (mean abs), "
          f"effector {hal['per_frame']['effector_mm_mean']:.1f} mm")
    print("| frames dropped | tracker | joint error (deg) all / dropped frames | effector error (mm) all / dropped frames "
          "| orientation flips (3 compounds) |")
    print("|---|---|---|---|---|")
    for r in hal["tracked"]:
        jd = "-" if r["joint_deg_dropped_frames"] is None else f"{r['joint_deg_dropped_frames']:.2f}"
        ed = "-" if r["effector_mm_dropped_frames"] is None else f"{r['effector_mm_dropped_frames']:.1f}"
        tracker = ("RTS smoother" + (" + flip branch" if r["resolve_flips"] else "")) if r["smoother"] else "filter"
        print(f"| {100 * r['dropped_actual']:.0f} % | {tracker} | "
              f"{r['joint_deg_mean']:.2f} / {jd} | {r['effector_mm_mean']:.1f} / {ed} | {r['orientation_flips']} |")
    if "joint_ratio_30_to_clean" in hal:
        print(f"joint error (RTS smoother + flip branch), 30 % of frames dropped / none dropped: "
              f"{hal['joint_ratio_30_to_clean']:.2f} (target <= 1.5)")
    effects, recorded = [], []
    if args.effect_views > 0:
        from ._perception_effects import EFFECTS, effect_row, print_effects, record_rows

        effects = [effect_row(name, effect, max(args.effect_views, 6), args.effect_views, rng,
                              max(args.effect_calibrations, 1))
                   for name, effect in EFFECTS.items()]
        recorded = record_rows(max(args.effect_views, 6), rng)
        print_effects(effects, recorded)
    if args.out is not None:
        write_json(args.out, {"format_version": FORMAT_VERSION, "benchmark": NAME, "bins": sweep["bins"],
                              "noise_model": fitted.__dict__, "hal": hal, "effects": effects, "record": recorded})
    return 0

"""Real-camera effects for ``dbnimit bench perception``: one row per effect (lens distortion, defocus blur, sensor
noise, ink spread, hand-held motion blur) of a printed ChArUco board rendered with exact truth
(:func:`dbnimit.perception.synthetic.render_board`), and ``record`` on stills and on a hand-held video.

Per effect: the camera is calibrated from board views (``dbnimit calibrate``'s functions), then other views at
0.4–1.2 m are perceived with the calibrated intrinsics: the board as one body against one plain
``cv2.solvePnP`` over all marker corners, each marker's position with its printed and with its apparent size
(ink spread measured by the calibration), orientation flips (> 10° off) and error / predicted σ — for the board
also whitened by its predicted 3 × 3 position covariance (:func:`_whitened`).
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from dbnimit.perception.boards import BoardSpec, board_compound
from dbnimit.perception.calibration import calibrate, detect_board_view
from dbnimit.perception.camera_model import CameraIntrinsics, CornerNoiseModel
from dbnimit.perception.compounds import observe_compound
from dbnimit.perception.flips import ambiguous_markers, choose_by_neighbours
from dbnimit.perception.marker_map import MarkerMap
from dbnimit.perception.markers import MarkerDetector
from dbnimit.perception.record import record_frames
from dbnimit.perception.synthetic import render_board

SPEC = BoardSpec.from_dict({"type": "charuco", "squares": [7, 5], "square_length": 0.04, "marker_length": 0.03,
                            "dictionary": "DICT_4X4_50"})
CAMERA = CameraIntrinsics(fx=600.0, fy=600.0, cx=321.5, cy=238.0, width=640, height=480)
BASE = {"noise_std": 1.5}
EFFECTS = {
    "sharp": {},
    "lens distortion (k1 -0.28, k2 0.12)": {"dist": [-0.28, 0.12, 0.0, 0.0, 0.0]},
    "defocus blur (σ 1.2 px)": {"blur_px": 1.2},
    "sensor noise (σ 6 grey levels)": {"noise_std": 6.0},
    "ink spread (0.4 mm per edge)": {"ink_spread": 0.0004},
    "hand-held motion blur (4 px)": {"motion_px": 4.0},
}
TO_SIGMA = np.sqrt(np.pi / 8.0)   # mean norm of a 3-D Gaussian error = σ √(8/π)
CHI3_MEDIAN = 1.5382              # median of the norm of a 3-D standard normal: √(χ²₃ median 2.366)


def _whitened(error: np.ndarray, covariance: np.ndarray | None) -> float | None:
    """√(eᵀ Σ⁻¹ e) / its median for a correct Σ: 1 in the median whatever the shape of Σ. (``|e| √(π/8) / σ``
    with one per-axis σ is 1 only for round errors; for a board's, nearly all along the ray, it is ~0.73.)"""
    if covariance is None:
        return None
    return float(np.sqrt(error @ np.linalg.solve(covariance, error))) / CHI3_MEDIAN


def _pose(rng: np.random.Generator, distance: tuple[float, float], tilt: float) -> np.ndarray:
    centre = np.array([0.14, 0.10, 0.0])
    R = Rotation.from_rotvec(np.r_[rng.uniform(-tilt, tilt, 2), rng.uniform(-0.4, 0.4)]).as_matrix()
    d = rng.uniform(*distance)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.r_[rng.uniform(-0.25, 0.25, 2) * d, d] - R @ centre
    return T


def _render(camera: CameraIntrinsics, T: np.ndarray, effect: dict, rng: np.random.Generator) -> np.ndarray:
    options = {**BASE, **{k: v for k, v in effect.items() if k != "dist"}}
    if "motion_px" in options:
        options["motion_angle"] = float(rng.uniform(0, np.pi))
    return render_board(camera, T, SPEC, rng=rng, **options)


def _rot_error(A: np.ndarray, B: np.ndarray) -> float:
    return float((Rotation.from_matrix(A[:3, :3]).inv() * Rotation.from_matrix(B[:3, :3])).magnitude())


def _plain_pnp(detections, intrinsics: CameraIntrinsics) -> np.ndarray:
    board = SPEC.opencv_board()
    where = {int(i): np.asarray(c).reshape(4, 3) for i, c in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints())}
    obj = np.concatenate([where[d.marker_id] for d in detections])
    img = np.concatenate([d.corners for d in detections])
    _, rvec, tvec = cv2.solvePnP(obj, img, intrinsics.K, intrinsics.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
    return T


def effect_row(name: str, effect: dict, calibration_views: int, pose_views: int, rng: np.random.Generator,
               calibrations: int = 1) -> dict:
    """Calibrate under ``effect`` (``calibrations`` times, each from its own views), then perceive the board and its
    markers in ``pose_views`` other views per calibration; one row of figures (per-calibration figures: medians).

    Every view perceived with one calibration shares that calibration's error, which is most of the board's position
    error at these distances (d · σ_f: 0.1 % of fx is 0.8 mm at 0.8 m): the board's error / σ with the calibrated
    intrinsics is a sample of as many calibration errors as there are calibrations. The board's error / σ with the
    true intrinsics and no calibration term checks the corner noise model alone."""
    camera = CameraIntrinsics(CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy, CAMERA.width, CAMERA.height,
                              np.asarray(effect.get("dist", [0.0] * 5), float))
    compound = board_compound("board", SPEC)
    cals, fx_over_std = [], []
    ours, plain, ratio_board, ratio_board_one, ratio_board_exact = [], [], [], [], []
    white_board, white_board_exact = [], []
    marker_printed, marker_apparent, ratio_marker, ratio_marker_one, flips, neighbour_flips, markers = \
        [], [], [], [], 0, 0, 0
    unreported, reported, reported_wrong = 0, 0, 0
    for c in range(calibrations):
        views = []
        for k in range(calibration_views):
            view, why = detect_board_view(_render(camera, _pose(rng, (0.3, 0.55), 0.6), effect, rng), SPEC,
                                          f"c{c}.{k}")
            views.append(view if view is not None else (f"c{c}.{k}", why))
        cal = calibrate(views, (camera.width, camera.height), SPEC)
        cals.append(cal)
        K = cal.intrinsics
        fx_over_std.append(abs(K.fx - camera.fx) / cal.std["fx"])
        apparent = SPEC.marker_length - 2 * (cal.ink_spread or 0.0)
        one_number = CornerNoiseModel(corner_sigma=cal.marker_corner_sigma or CornerNoiseModel.corner_sigma,
                                      focal_sigma=cal.std["fx"] / K.fx,
                                      principal_sigma=float(np.hypot(cal.std["cx"], cal.std["cy"]) / np.sqrt(2) / K.fx))
        noise = replace(one_number, edge_scale=cal.edge_sigma_scale)     # each marker's corner σ from its edge fits
        corner_only = replace(noise, focal_sigma=0.0, principal_sigma=0.0)
        exact = MarkerDetector("DICT_4X4_50", camera, None, {i: apparent for i in compound.marker_ids})
        printed = MarkerDetector("DICT_4X4_50", K, None, compound.marker_lengths)
        measured = MarkerDetector("DICT_4X4_50", K, None, {i: apparent for i in compound.marker_ids})
        for _ in range(pose_views):
            truth = _pose(rng, (0.4, 1.2), 0.8)
            image = _render(camera, truth, effect, rng)
            for detector, errors in ((printed, marker_printed), (measured, marker_apparent)):
                dets = detector.detect(image)
                for d in dets:
                    true_marker = truth @ compound.compound_T_markers[d.marker_id]
                    e = float(np.linalg.norm(d.camera_T_marker[:3, 3] - true_marker[:3, 3]))
                    errors.append(e)
                    if detector is measured:
                        markers += 1
                        flips += _rot_error(d.camera_T_marker, true_marker) > np.radians(10.0)
                        sp, _ = noise.marker_sigmas(d.camera_T_marker, d.marker_length, d.cos_angle, K, d.corner_sigma)
                        ratio_marker.append(e * TO_SIGMA / sp)
                        sp, _ = one_number.marker_sigmas(d.camera_T_marker, d.marker_length, d.cos_angle, K)
                        ratio_marker_one.append(e * TO_SIGMA / sp)
            dets = measured.detect(image)
            lone = ambiguous_markers(dets, [], K, noise)        # each marker as if it were alone in view
            for d in dets:
                wrong = _rot_error(d.camera_T_marker, truth @ compound.compound_T_markers[d.marker_id]) \
                    > np.radians(10.0)
                reported += d.marker_id in lone
                reported_wrong += wrong and d.marker_id in lone
                unreported += wrong and d.marker_id not in lone
            for d in choose_by_neighbours(dets, [compound]):      # each marker's IPPE branch chosen by its neighbours
                neighbour_flips += _rot_error(d.camera_T_marker, truth @ compound.compound_T_markers[d.marker_id]) \
                    > np.radians(10.0)
            if len(dets) < 4:
                continue
            obs = observe_compound(compound, dets, noise, intrinsics=K)
            e = float(np.linalg.norm(obs.position - truth[:3, 3]))
            ours.append((e, _rot_error(obs.world_T_compound, truth)))
            ratio_board.append(e * TO_SIGMA / obs.sigma_position)
            white_board.append(_whitened(obs.position - truth[:3, 3], obs.position_covariance))
            ratio_board_one.append(e * TO_SIGMA
                                   / observe_compound(compound, dets, one_number, intrinsics=K).sigma_position)
            exact_dets = exact.detect(image)
            if len(exact_dets) >= 4:
                o = observe_compound(compound, exact_dets, corner_only, intrinsics=camera)
                ratio_board_exact.append(float(np.linalg.norm(o.position - truth[:3, 3])) * TO_SIGMA / o.sigma_position)
                white_board_exact.append(_whitened(o.position - truth[:3, 3], o.position_covariance))
            P = _plain_pnp(dets, K)
            plain.append((float(np.linalg.norm(P[:3, 3] - truth[:3, 3])), _rot_error(P, truth)))
    ours, plain = np.array(ours), np.array(plain)

    def median(values) -> float | None:
        values = [v for v in values if v is not None]
        return float(np.median(values)) if values else None

    spread = median([c.ink_spread for c in cals])
    return {"effect": name, "calibrations": calibrations, "views": median([len(c.view_rms) for c in cals]),
            "rms_px": median([c.rms for c in cals]),
            "fx_error_pct": median([100 * abs(c.intrinsics.fx / camera.fx - 1) for c in cals]),
            "fx_error_over_std": median(fx_over_std),
            "ink_spread_mm": None if spread is None else 1e3 * spread,
            "marker_corner_sigma_px": median([c.marker_corner_sigma for c in cals]),
            "edge_sigma_scale": median([c.edge_sigma_scale for c in cals]),
            "board_error_over_sigma_true_intrinsics": float(np.median(ratio_board_exact)),
            "board_whitened_error": median(white_board),
            "board_whitened_error_true_intrinsics": median(white_board_exact),
            "board_mm": 1e3 * float(np.median(ours[:, 0])), "plain_pnp_mm": 1e3 * float(np.median(plain[:, 0])),
            "board_deg": float(np.degrees(np.median(ours[:, 1]))), "plain_pnp_deg": float(np.degrees(np.median(plain[:, 1]))),
            "marker_printed_mm": 1e3 * float(np.median(marker_printed)),
            "marker_apparent_mm": 1e3 * float(np.median(marker_apparent)),
            "markers": markers, "flips": int(flips), "flips_with_neighbours": int(neighbour_flips),
            "lone_flips_unreported": int(unreported), "lone_reported_ambiguous": int(reported),
            "lone_reported_ambiguous_wrong": int(reported_wrong),
            "marker_error_over_sigma": float(np.median(ratio_marker)),
            "board_error_over_sigma": float(np.median(ratio_board)),
            "marker_error_over_sigma_one_number": float(np.median(ratio_marker_one)),
            "board_error_over_sigma_one_number": float(np.median(ratio_board_one))}


def record_rows(frames: int, rng: np.random.Generator) -> list[dict]:
    """``record`` of the board (as the effector: the body recorded) on independent photos and on a hand-held
    video around it (grey noise 3, 2 px motion blur; true intrinsics), 10 frames a second, and of one photo with a
    map that names no effector (the board and its marker 3 read alone: poses only); board error of the recording
    against the per-frame estimates, and what record reported."""
    board = {"board": {"board": SPEC.to_dict()}}
    maps = {"stills": {"compounds": board, "effector": "board"}, "video": {"compounds": board, "effector": "board"},
            "one photo, no effector": {"compounds": {**board, "m3": {"marker_length": SPEC.marker_length,
                                                                     "markers": {3: None}}}}}
    rows = []
    centre = np.array([0.14, 0.10, 0.0])
    for kind, layout in maps.items():
        marker_map = MarkerMap.from_dict({"dictionary": "DICT_4X4_50", **layout}, "bench")
        truths = []
        for k in range(1 if kind.startswith("one") else frames):
            if kind != "video":
                T = _pose(rng, (0.4, 1.0), 0.7)
            else:     # a hand-held camera moving smoothly around the resting board
                s = k / max(frames - 1, 1)
                R = Rotation.from_rotvec([0.5 * np.sin(2 * s) - 0.2, 0.4 * s - 0.2, 0.1 * np.sin(3 * s)]).as_matrix()
                T = np.eye(4)
                T[:3, :3] = R
                T[:3, 3] = np.r_[0.03 * np.sin(4 * s), 0.02 * np.cos(3 * s), 0.6 + 0.15 * s] - R @ centre
            truths.append(T)
        shaky = {"noise_std": 3.0, "motion_px": 2.0}      # a hand-held exposure
        images = [(k / 10.0, _render(CAMERA, T, shaky, rng), f"{kind}{k:02d}") for k, T in enumerate(truths)]
        rec = record_frames(images, CAMERA, marker_map, noise=CornerNoiseModel())
        truth_p = np.array([T[:3, 3] for T in truths])
        per_frame = np.array([o.position if o is not None else np.full(3, np.nan) for o in rec.observations["board"]])
        recorded = rec.demonstration.effector.position if rec.demonstration is not None else \
            np.array([f["bodies"]["board"]["position"] for f in rec.poses()["frames"]])
        err_rec = np.linalg.norm(recorded - truth_p, axis=1)
        err_frame = np.linalg.norm(per_frame - truth_p, axis=1)
        rows.append({"frames": kind, "motion_chosen": rec.motion, "record_mm": 1e3 * float(np.median(err_rec)),
                     "record_worst_mm": 1e3 * float(np.max(err_rec)),
                     "per_frame_mm": 1e3 * float(np.nanmedian(err_frame)),
                     "ratio": float(np.median(err_rec) / np.nanmedian(err_frame)),
                     "jumps_reported": sum(len(v) for v in rec.jumps.values()),
                     "demonstration": rec.demonstration is not None})
    return rows


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def print_effects(rows: list[dict], record: list[dict]) -> None:
    print("\nReal-camera effects (ChArUco 7x5, 40 mm squares, 30 mm markers; 640x480, f = 600 px; calibrated, then "
          "perceived at 0.4-1.2 m with the calibrated intrinsics):")
    print("| effect | calib. views / RMS (px) | fx error (abs) / its σ | ink spread (mm) | marker corner σ (px) | board: ours / plain "
          "PnP (mm) | board (deg) | marker position, printed / apparent size (mm) | flips alone / by neighbours | "
          "error/σ marker / board "
          "(one-number σ) | error/σ marker / board (edge-fit σ) | board error/σ, true intrinsics | board whitened "
          "error, calibrated / true intrinsics | lone markers: flips not reported / reported ambiguous (of them > 10° "
          "off) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        spread = "-" if r["ink_spread_mm"] is None else f"{r['ink_spread_mm']:.2f}"
        print(f"| {r['effect']} | {r['views']:.0f} / {r['rms_px']:.3f} | {r['fx_error_pct']:.2f} % / "
              f"{r['fx_error_over_std']:.2f} | {spread} | "
              f"{r['marker_corner_sigma_px']:.3f} | {r['board_mm']:.2f} / {r['plain_pnp_mm']:.2f} | "
              f"{r['board_deg']:.2f} / {r['plain_pnp_deg']:.2f} | {r['marker_printed_mm']:.1f} / "
              f"{r['marker_apparent_mm']:.1f} | {r['flips']} / {r['flips_with_neighbours']} of {r['markers']} | "
              f"{r['marker_error_over_sigma_one_number']:.2f} / {r['board_error_over_sigma_one_number']:.2f} | "
              f"{r['marker_error_over_sigma']:.2f} / {r['board_error_over_sigma']:.2f} | "
              f"{r['board_error_over_sigma_true_intrinsics']:.2f} | "
              f"{_fmt(r['board_whitened_error'])} / {_fmt(r['board_whitened_error_true_intrinsics'])} | "
              f"{r['lone_flips_unreported']} / {r['lone_reported_ambiguous']} ({r['lone_reported_ambiguous_wrong']}) |")
    print("\nrecord on independent photos, on a hand-held video and on one photo (the board recorded; errors vs truth):")
    print("| frames | chosen | recorded board (mm) median / worst | per-frame estimate (mm) | ratio | jumps reported "
          "| demonstration |")
    print("|---|---|---|---|---|---|---|")
    for r in record:
        print(f"| {r['frames']} | {r['motion_chosen']} | {r['record_mm']:.2f} / {r['record_worst_mm']:.2f} | "
              f"{r['per_frame_mm']:.2f} | {r['ratio']:.2f} | {r['jumps_reported']} | "
              f"{'yes' if r['demonstration'] else 'no (poses only)'} |")

"""Real photographs for ``dbnimit bench perception --photos FOLDER``: dbnimit's calibration against OpenCV's own on
the same images and, for a ChArUco board, the board's and each marker's pose against the pose its chessboard
corners give.

The folder holds the photos and ``board.yaml`` (a board declaration as in the marker map: ``type``, ``squares``,
``square_length``, ``marker_length``, ``dictionary``, ...; or give ``--photos-board``). Photos are not shipped with
dbnimit (their licences are their authors'); docs/perception.md names public sets and the figures they gave.

- *Calibration*: ``dbnimit calibrate``'s functions (:func:`~dbnimit.perception.calibration.detect_board_view`,
  :func:`~dbnimit.perception.calibration.calibrate`) against OpenCV's plain recipe on the same photos and, when
  ours left views out, on the views ours used: chessboard ``cv2.findChessboardCorners`` + ``cv2.cornerSubPix``
  (11 × 11 window), ChArUco ``cv2.aruco.CharucoDetector`` with its default parameters +
  ``board.matchImagePoints``; then ``cv2.calibrateCamera`` with 5 distortion coefficients. A calibration dbnimit
  refuses is reported with its reason, and the poses below then use OpenCV's intrinsics.
- *Poses* (ChArUco): the reference is one ``cv2.solvePnP`` over the view's ChArUco corners (X-junctions: unmoved
  by ink spread and blur). Against it: the board as one body (``observe_compound`` of ``board_compound``, what
  ``record`` does) and one plain ``cv2.solvePnP`` over all detected marker corners; each marker's own IPPE pose
  with its printed and with its apparent side (printed minus twice the ink spread, measured by
  :func:`~dbnimit.perception.calibration.ink_spread` from these photos); markers more than 10° off (flips) read
  alone and with the branch their board neighbours choose.
- *Marker centres* (ChArUco): one ``cv2.solvePnP`` over the markers' centres alone — each the crossing of its
  detected corners' diagonals after undistortion, the exact image of the centre under perspective and unmoved by
  ink spread or by the marker's size — and each estimate's signed error along the viewing ray. It tells a misfit
  of the markers' sizes (which the centres do not see) from one of the board's marker layout against its
  chessboard corners (which they do).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from dbnimit.errors import ConfigError
from dbnimit.fileio import load_yaml
from dbnimit.perception.boards import BoardSpec, board_compound
from dbnimit.perception.calibration import MIN_VIEWS, CalibrationError, calibrate, detect_board_view, ink_spread
from dbnimit.perception.camera_model import CameraIntrinsics, CornerNoiseModel
from dbnimit.perception.compounds import observe_compound
from dbnimit.perception.flips import ambiguous_markers, choose_by_neighbours
from dbnimit.perception.markers import MarkerDetector
from dbnimit.perception.record import iter_frames

FLIP_DEG = 10.0


def load_board(folder: Path, board_file: Path | None) -> BoardSpec:
    """The board of a photo folder: ``board_file``, else ``FOLDER/board.yaml``."""
    path = board_file if board_file is not None else folder / "board.yaml"
    if not path.is_file():
        raise ConfigError(f"{path}: expected the board's declaration (type, squares, square_length, marker_length, "
                          "dictionary) beside the photos, or --photos-board FILE")
    data = load_yaml(path)
    return BoardSpec.from_dict(data.get("board", data) if isinstance(data, dict) else data, str(path))


def _opencv_points(gray: np.ndarray, spec: BoardSpec):
    """OpenCV's plain recipe for one photo's board corners: (object points, image points) or None."""
    if spec.kind == "chessboard":
        pattern = (spec.squares[0] - 1, spec.squares[1] - 1)
        found, corners = cv2.findChessboardCorners(gray, pattern)
        if not found:
            return None
        corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001))
        return spec.corner_points().astype(np.float32), corners.astype(np.float32)
    board = spec.opencv_board()
    ch_corners, ch_ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    if ch_ids is None or len(ch_ids) < 6:
        return None
    obj, img = board.matchImagePoints(ch_corners, ch_ids)
    return obj.astype(np.float32), img.astype(np.float32)


def _opencv_calibration(points: dict, size: tuple[int, int]) -> dict:
    obj = [points[k][0] for k in points]
    img = [points[k][1] for k in points]
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, size, None, None)
    return {"views": len(obj), "rms_px": float(rms), "fx": float(K[0, 0]), "fy": float(K[1, 1]),
            "cx": float(K[0, 2]), "cy": float(K[1, 2]), "dist": np.asarray(dist, float).ravel().tolist()}


def _T(rvec, tvec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = cv2.Rodrigues(np.asarray(rvec, float))[0], np.asarray(tvec, float).ravel()
    return T


def _rot_deg(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.degrees((Rotation.from_matrix(A[:3, :3]).inv() * Rotation.from_matrix(B[:3, :3])).magnitude()))


def _centre_pixels(detections, K: CameraIntrinsics) -> np.ndarray:
    """(k, 2) each marker's centre in the undistorted image: the crossing of its corners' diagonals."""
    out = []
    for d in detections:
        u = cv2.undistortPoints(np.asarray(d.corners, float).reshape(-1, 1, 2), K.K, K.dist, P=K.K).reshape(4, 2)
        h = np.hstack([u, np.ones((4, 1))])
        x = np.cross(np.cross(h[0], h[2]), np.cross(h[1], h[3]))
        out.append(x[:2] / x[2])
    return np.array(out)


def _layout_scale(detections, compound, K: CameraIntrinsics, camera_T_board: np.ndarray) -> float:
    """How much larger (relative) the markers' centres are laid out than declared, about their mean, on the board
    plane where the chessboard corners' pose puts it: each centre's ray met with that plane, then the least-squares
    scale of the offsets from the declared centres."""
    pixels = _centre_pixels(detections, K)
    rays = np.c_[(pixels - [K.cx, K.cy]) / [K.fx, K.fy], np.ones(len(pixels))]
    R, t = camera_T_board[:3, :3], camera_T_board[:3, 3]
    n = R[:, 2]
    found = ((rays * ((n @ t) / (rays @ n))[:, None]) - t) @ R           # rows: R.T (s ray - t), board frame
    declared = np.array([compound.compound_T_markers[d.marker_id][:3, 3] for d in detections])
    arm = (declared - declared.mean(axis=0))[:, :2].ravel()
    return float(arm @ (found - declared)[:, :2].ravel() / (arm @ arm))


def photos_study(folder: Path, board_file: Path | None = None) -> dict:
    """Calibrate from the photos in ``folder`` (dbnimit and OpenCV), then, for a ChArUco board, the poses."""
    spec = load_board(folder, board_file)
    photos = [(label, image) for _, image, label in iter_frames(folder)]
    size = (photos[0][1].shape[1], photos[0][1].shape[0])
    views, reference_points = [], {}
    for label, image in photos:
        view, why = detect_board_view(image, spec, label)
        views.append(view if view is not None else (label, why))
        pts = _opencv_points(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), spec)
        if pts is not None:
            reference_points[label] = pts
    out = {"folder": folder.name, "board": spec.to_dict(), "photos": len(photos), "image_size": list(size)}
    out["opencv_all"] = _opencv_calibration(reference_points, size) if len(reference_points) >= 3 else None
    try:
        cal = calibrate(views, size, spec)
    except CalibrationError as exc:
        cal = None
        out["dbnimit"] = {"refused": str(exc)}
        usable = sum(hasattr(v, "object_points") for v in views)
        if 3 <= usable < MIN_VIEWS:       # what else the views lack, had there been enough of them
            try:
                calibrate(views, size, spec, min_views=3)
            except CalibrationError as again:
                out["dbnimit"]["refused_with_3_views_allowed"] = str(again)
    if cal is not None:
        K = cal.intrinsics
        out["dbnimit"] = {"views": len(cal.view_rms), "rms_px": cal.rms, "fx": K.fx, "fy": K.fy, "cx": K.cx,
                          "cy": K.cy, "dist": np.asarray(K.dist, float).tolist(), "skipped": cal.skipped,
                          "median_view_rms_px": float(np.median(list(cal.view_rms.values()))),
                          "tilt_spread_deg": cal.tilt_spread_deg, "coverage": cal.coverage,
                          "ink_spread_mm": None if cal.ink_spread is None else 1e3 * cal.ink_spread}
        same = {k: v for k, v in reference_points.items() if k in cal.view_rms}
        out["opencv_same_views"] = _opencv_calibration(same, size) if len(same) >= 3 else None
        ref = out["opencv_same_views"] or out["opencv_all"]
        if ref is not None:
            # fx, fy relative to their value; cx, cy relative to fx (an angle: a principal point 1 % of cx off is
            # nothing at the image centre)
            out["difference_pct"] = {k: 100.0 * (out["dbnimit"][k] - ref[k]) / ref[k if k in ("fx", "fy") else "fx"]
                                     for k in ("fx", "fy", "cx", "cy")}
            out["difference_px"] = {k: out["dbnimit"][k] - ref[k] for k in ("fx", "fy", "cx", "cy")}
        intrinsics = K
    elif out["opencv_all"] is not None:
        o = out["opencv_all"]
        intrinsics = CameraIntrinsics(o["fx"], o["fy"], o["cx"], o["cy"], size[0], size[1], np.asarray(o["dist"]))
    else:
        return out
    if spec.kind == "charuco":
        out["poses"] = _charuco_poses(photos, views, spec, intrinsics, "dbnimit" if cal is not None else "OpenCV")
    return out


def _charuco_poses(photos, views, spec: BoardSpec, K: CameraIntrinsics, intrinsics_from: str) -> dict:
    """Board and per-marker poses against each view's ChArUco-corner pose."""
    compound = board_compound("board", spec)
    board = spec.opencv_board()
    where = {int(i): np.asarray(c).reshape(4, 3) for i, c in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints())}
    references = {}
    for view in views:
        if hasattr(view, "object_points"):
            ok, rvec, tvec = cv2.solvePnP(view.object_points, view.image_points, K.K, K.dist)
            if ok:
                references[view.label] = _T(rvec, tvec)
    used = [v for v in views if hasattr(v, "label") and v.label in references]
    spread = ink_spread(used, K, references, spec)
    apparent = spec.marker_length - 2.0 * (spread[0] if spread is not None else 0.0)
    noise = CornerNoiseModel(corner_sigma=spread[1], edge_scale=spread[2]) if spread is not None else CornerNoiseModel()
    printed = MarkerDetector(spec.dictionary, K, None, compound.marker_lengths)
    measured = MarkerDetector(spec.dictionary, K, None, {i: apparent for i in compound.marker_ids})
    board_err, plain_err, centres_err, printed_err, apparent_err = [], [], [], [], []
    depth = {"board": [], "plain": [], "centres": []}     # signed error along the viewing ray (m)
    layout = []
    flips = neighbour_flips = markers = unreported = reported = 0
    for label, image in photos:
        truth = references.get(label)
        if truth is None:
            continue
        for detector, errors in ((printed, printed_err), (measured, apparent_err)):
            for d in detector.detect(image):
                errors.append(float(np.linalg.norm(d.camera_T_marker[:3, 3]
                                                   - (truth @ compound.compound_T_markers[d.marker_id])[:3, 3])))
        dets = measured.detect(image)
        lone = ambiguous_markers(dets, [], K, noise)        # each marker as if it were alone in view
        for d in dets:
            markers += 1
            wrong = _rot_deg(d.camera_T_marker, truth @ compound.compound_T_markers[d.marker_id]) > FLIP_DEG
            flips += wrong
            reported += d.marker_id in lone
            unreported += wrong and d.marker_id not in lone
        for d in choose_by_neighbours(dets, [compound]):
            neighbour_flips += _rot_deg(d.camera_T_marker, truth @ compound.compound_T_markers[d.marker_id]) > FLIP_DEG
        if len(dets) < 2:
            continue
        obs = observe_compound(compound, dets, noise, intrinsics=K)
        board_err.append((float(np.linalg.norm(obs.position - truth[:3, 3])), _rot_deg(obs.world_T_compound, truth),
                          float(np.linalg.norm(truth[:3, 3]))))
        obj = np.concatenate([where[d.marker_id] for d in dets])
        img = np.concatenate([d.corners for d in dets])
        _, rvec, tvec = cv2.solvePnP(obj, img, K.K, K.dist, flags=cv2.SOLVEPNP_ITERATIVE)
        P = _T(rvec, tvec)
        plain_err.append((float(np.linalg.norm(P[:3, 3] - truth[:3, 3])), _rot_deg(P, truth)))
        ray = truth[:3, 3] / np.linalg.norm(truth[:3, 3])
        depth["board"].append(float((obs.position - truth[:3, 3]) @ ray))
        depth["plain"].append(float((P[:3, 3] - truth[:3, 3]) @ ray))
        if len(dets) >= 4:
            centres = np.array([compound.compound_T_markers[d.marker_id][:3, 3] for d in dets])
            _, rvec, tvec = cv2.solvePnP(centres, _centre_pixels(dets, K), K.K, None, flags=cv2.SOLVEPNP_ITERATIVE)
            centres_err.append(float(np.linalg.norm(tvec.ravel() - truth[:3, 3])))
            layout.append(_layout_scale(dets, compound, K, truth))
            depth["centres"].append(float((tvec.ravel() - truth[:3, 3]) @ ray))
    b, p = np.array(board_err), np.array(plain_err)
    return {"intrinsics_from": intrinsics_from, "views": len(b),
            "distance_m": [float(b[:, 2].min()), float(b[:, 2].max())] if len(b) else None,
            "board_mm": 1e3 * b[:, 0], "plain_pnp_mm": 1e3 * p[:, 0], "board_deg": b[:, 1], "plain_pnp_deg": p[:, 1],
            "centres_pnp_mm": 1e3 * np.array(centres_err),
            "depth_error_mm": {k: 1e3 * float(np.median(v)) if v else None for k, v in depth.items()},
            "marker_layout_scale_pct": 100 * np.array(layout),
            "ink_spread_mm": None if spread is None else 1e3 * spread[0],
            "marker_printed_mm": 1e3 * float(np.median(printed_err)) if printed_err else None,
            "marker_apparent_mm": 1e3 * float(np.median(apparent_err)) if apparent_err else None,
            "markers": markers, "flips": int(flips), "flips_with_neighbours": int(neighbour_flips),
            "lone_flips_unreported": int(unreported), "lone_reported_ambiguous": int(reported)}


def print_photos(study: dict) -> None:
    """The study as the tables docs/perception.md shows."""
    print(f"\nReal photos: {study['folder']} ({study['photos']} photos, {study['image_size'][0]}x"
          f"{study['image_size'][1]}; board {study['board']})")
    print("| calibration | views | RMS (px) | fx | fy | cx | cy |")
    print("|---|---|---|---|---|---|---|")
    ours = study["dbnimit"]
    if "refused" in ours:
        print(f"| dbnimit | refused: {ours['refused']} | | | | | |")
        if "refused_with_3_views_allowed" in ours:
            print(f"| dbnimit, 3 views allowed | refused: {ours['refused_with_3_views_allowed']} | | | | | |")
    else:
        print(f"| dbnimit | {ours['views']} | {ours['rms_px']:.3f} | {ours['fx']:.2f} | {ours['fy']:.2f} | "
              f"{ours['cx']:.2f} | {ours['cy']:.2f} |")
    for key, name in (("opencv_same_views", "OpenCV, the same views"), ("opencv_all", "OpenCV, every photo")):
        o = study.get(key)
        if o is not None:
            print(f"| {name} | {o['views']} | {o['rms_px']:.3f} | {o['fx']:.2f} | {o['fy']:.2f} | {o['cx']:.2f} | "
                  f"{o['cy']:.2f} |")
    if "difference_pct" in study:
        d = study["difference_pct"]
        px = study["difference_px"]
        print("dbnimit vs OpenCV (cx, cy in % of fx): " + ", ".join(f"{k} {px[k]:+.2f} px ({v:+.2f} %)"
                                                                    for k, v in d.items()))
    if "refused" not in ours and ours.get("skipped"):
        print("left out by dbnimit: " + "; ".join(f"{k}: {v}" for k, v in ours["skipped"].items()))
    poses = study.get("poses")
    if poses and poses["views"]:
        b, p = poses["board_mm"], poses["plain_pnp_mm"]
        print(f"\nposes against the ChArUco-corner pose ({poses['views']} views at {poses['distance_m'][0]:.2f}-"
              f"{poses['distance_m'][1]:.2f} m, intrinsics from {poses['intrinsics_from']}):")
        print("| | median | worst |")
        print("|---|---|---|")
        print(f"| board as one body (mm) | {np.median(b):.2f} | {b.max():.2f} |")
        print(f"| one PnP over all marker corners (mm) | {np.median(p):.2f} | {p.max():.2f} |")
        c = poses["centres_pnp_mm"]
        if len(c):
            print(f"| one PnP over the marker centres only (mm) | {np.median(c):.2f} | {c.max():.2f} |")
        print(f"| board as one body (deg) | {np.median(poses['board_deg']):.2f} | {poses['board_deg'].max():.2f} |")
        print(f"| one PnP over all marker corners (deg) | {np.median(poses['plain_pnp_deg']):.2f} | "
              f"{poses['plain_pnp_deg'].max():.2f} |")
        spread = "-" if poses["ink_spread_mm"] is None else f"{poses['ink_spread_mm']:.2f}"
        print(f"ratio board / PnP (median): {np.median(b) / np.median(p):.2f}; ink spread {spread} mm; marker position "
              f"median printed / apparent side {poses['marker_printed_mm']:.1f} / {poses['marker_apparent_mm']:.1f} mm; "
              f"flips alone / by neighbours {poses['flips']} / {poses['flips_with_neighbours']} of {poses['markers']}; "
              f"alone: flips not reported {poses['lone_flips_unreported']}, reported ambiguous "
              f"{poses['lone_reported_ambiguous']}")
        dz = poses["depth_error_mm"]
        print("signed error along the viewing ray, median (mm; < 0: nearer than the chessboard corners put it): "
              + ", ".join(f"{name} {dz[key]:+.2f}" for key, name in (("board", "board as one body"),
                                                                   ("plain", "PnP over marker corners"),
                                                                   ("centres", "PnP over marker centres"))
                          if dz[key] is not None))
        scale = poses["marker_layout_scale_pct"]
        if len(scale):
            print(f"the markers' centres laid out {np.median(scale):+.3f} % (median; {scale.min():+.3f} to "
                  f"{scale.max():+.3f} %) larger than declared, on the plane the chessboard corners put the board")


def to_json(study: dict) -> dict:
    """The study with its arrays as lists."""
    out = dict(study)
    if "poses" in out:
        out["poses"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in out["poses"].items()}
    return out

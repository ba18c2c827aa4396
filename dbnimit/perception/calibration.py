"""Camera calibration from views of a printed board (``dbnimit calibrate``): intrinsics, residuals, coverage.

Each view's board corners are found by OpenCV (ChArUco: ``cv2.aruco.CharucoDetector``; chessboard:
``cv2.findChessboardCornersSB``), then ``cv2.calibrateCameraExtended`` fits the pinhole matrix and the
distortion coefficients. What a user needs to trust the result is reported with it: the RMS reprojection
error and each view's, the standard deviations OpenCV estimates for fx, fy, cx, cy, which part of the image
the corners covered, and the spread of the board's tilts. A calibration that cannot be right is refused
with the reason (:class:`CalibrationError`): too few views with the board, the board at one tilt in every
view (focal length and distance cannot be told apart), or a focal length left uncertain by the views.

On a ChArUco board the markers' *apparent* size is measured too (:func:`ink_spread`): the chessboard
corners (X-junctions, unmoved when ink spreads or the camera blurs, since both neighbouring squares shrink
alike) fix each view's pose, and the markers' detected corners — refined as ``record`` refines them —
give how far the white spread into each black square's edge. ``record`` subtracts it from the printed
marker side.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import cv2
import numpy as np

from ..errors import DataError
from .boards import BoardSpec, board_T_marker_from_corners
from .camera_model import CameraIntrinsics
from .edge_refine import edge_corners
from .markers import marker_corner_points

__all__ = ["CalibrationError", "BoardView", "CalibrationResult", "detect_board_view", "calibrate",
           "coverage_image", "ink_spread", "DISTORTION_MODELS", "MIN_VIEWS", "MIN_TILT_SPREAD_DEG",
           "MAX_FOCAL_STD"]

DISTORTION_MODELS = {4: cv2.CALIB_FIX_K3, 5: 0, 8: cv2.CALIB_RATIONAL_MODEL}
"""Number of distortion coefficients -> calibrateCamera flags (k1 k2 p1 p2; + k3; + k4 k5 k6)."""
MIN_VIEWS = 6
"""Fewest views with the board found that a calibration is computed from."""
MIN_CORNERS = 6
"""Fewest corners of one view (OpenCV's ChArUco calibration needs 4 non-collinear; 6 leave some redundancy)."""
MIN_TILT_SPREAD_DEG = 10.0
"""deg: the board's normals over all views must span at least this angle (else focal length ~ distance)."""
MAX_FOCAL_STD = 0.02
"""Largest standard deviation of fx, fy relative to their value that a calibration is accepted with."""
OUTLIER_VIEW = 3.0
"""A view whose RMS exceeds this many times the median view's (and 0.5 px) is left out and the fit redone."""
COVERAGE_CELLS = (8, 6)
"""The image is cut into this many cells (across, down) to say how much of it the corners covered."""


class CalibrationError(DataError):
    """The views cannot give a trustworthy calibration (the message says why and what to take instead)."""


@dataclass(frozen=True)
class BoardView:
    """One image's board corners: board-frame points (n, 3), their pixels (n, 2), and the markers seen."""

    label: str
    object_points: np.ndarray
    image_points: np.ndarray
    marker_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    marker_corners: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 2)))
    marker_edge_sigmas: np.ndarray | None = None   # px per marker: the corner σ its edge fits imply (NaN: no fit)


def _gray(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    return image


def detect_board_view(image: np.ndarray, spec: BoardSpec, label: str = "image",
                      refine_markers: bool = True) -> tuple[BoardView | None, str]:
    """The board's corners in ``image`` and ``"ok"``, or None and why not (a sentence for the user).

    ``refine_markers``: the ChArUco markers' corners are refined by fitted edge lines, as ``record``'s
    detector does (:mod:`.edge_refine`), so the apparent marker size measured from them is the one ``record``
    will see."""
    gray = _gray(image)
    if spec.kind == "chessboard":
        pattern = (spec.squares[0] - 1, spec.squares[1] - 1)
        flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        found, corners = cv2.findChessboardCornersSB(gray, pattern, flags=flags)
        if not found:
            return None, f"no complete {pattern[0]}x{pattern[1]} inner-corner chessboard found"
        return BoardView(label, spec.corner_points(), corners.reshape(-1, 2).astype(float)), "ok"
    board = spec.opencv_board()
    if spec.kind == "grid":
        detector = cv2.aruco.ArucoDetector(board.getDictionary(), cv2.aruco.DetectorParameters())
        corners, ids, _ = detector.detectMarkers(gray)
        if ids is None or len(ids) < 2:
            return None, "fewer than 2 of the grid's markers found"
        obj, img = board.matchImagePoints(corners, ids)
        if obj is None or len(obj) < 4 * 2:
            return None, "fewer than 2 of the grid's markers found"
        return BoardView(label, obj.reshape(-1, 3).astype(float), img.reshape(-1, 2).astype(float)), "ok"
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.CharucoDetector(board, cv2.aruco.CharucoParameters(), params)
    ch_corners, ch_ids, m_corners, m_ids = detector.detectBoard(gray)
    if m_ids is None or len(m_ids) == 0:
        return None, "no marker of the board found (wrong dictionary or first_id?)"
    if ch_ids is None or len(ch_ids) < MIN_CORNERS:
        n = 0 if ch_ids is None else len(ch_ids)
        hint = " (a board from OpenCV < 4.6 or calib.io with an even number of rows needs legacy: true)" \
            if spec.squares[1] % 2 == 0 and n == 0 else ""
        return None, f"{n} ChArUco corners found, expected at least {MIN_CORNERS}{hint}"
    if board.checkCharucoCornersCollinear(ch_ids):
        return None, "the ChArUco corners found lie on one line"
    obj = spec.corner_points()[ch_ids.ravel()]
    m_corners = np.array([c.reshape(4, 2) for c in m_corners], float)
    if refine_markers:
        cells = int(board.getDictionary().markerSize) + 2
        gray_f = gray.astype(np.float32)
        fits = [edge_corners(gray_f, c, cells) for c in m_corners]
        m_corners = np.array([c for c, _ in fits])
        sigmas = np.array([np.nan if s is None else s for _, s in fits])
        return BoardView(label, obj, ch_corners.reshape(-1, 2).astype(float), m_ids.ravel().astype(int), m_corners,
                         sigmas), "ok"
    return BoardView(label, obj, ch_corners.reshape(-1, 2).astype(float), m_ids.ravel().astype(int), m_corners), "ok"


@dataclass(frozen=True)
class CalibrationResult:
    """Intrinsics and what says how far to trust them."""

    intrinsics: CameraIntrinsics
    rms: float                                 # px, over all corners of the views used
    view_rms: dict[str, float]                 # px, per view used
    std: dict[str, float]                      # px: standard deviations of fx, fy, cx, cy (OpenCV's estimate)
    skipped: dict[str, str]                    # label -> why the view was not used
    coverage: float                            # fraction of COVERAGE_CELLS holding a corner of some view
    tilt_spread_deg: float                     # largest angle between two views' board normals
    tilts_deg: dict[str, float]                # per view: board normal vs the optical axis
    camera_T_boards: dict[str, np.ndarray]     # per view used (4x4)
    views: tuple[BoardView, ...]
    ink_spread: float | None = None            # m: white spread into each black edge (ChArUco), None if unmeasured
    marker_corner_sigma: float | None = None   # px: noise of the markers' corners seen face-on (ChArUco)
    edge_sigma_scale: float | None = None      # the markers' corner errors in units of their edge-fit σ (ChArUco)
    warnings: tuple[str, ...] = ()

    def to_yaml_dict(self, spec: BoardSpec) -> dict:
        """What ``dbnimit calibrate`` writes: the intrinsics ``record --intrinsics`` reads, plus the fit's
        figures under ``calibration`` (ignored by ``record``), the measured ``ink_spread`` and ``marker_corner_sigma``
        (used by ``record``)."""
        out = self.intrinsics.to_dict()
        out["calibration"] = {"rms_px": round(self.rms, 4), "views": len(self.view_rms),
                              "std_px": {k: round(v, 3) for k, v in self.std.items()},
                              "coverage": round(self.coverage, 3), "tilt_spread_deg": round(self.tilt_spread_deg, 1),
                              "board": spec.to_dict()}
        if self.ink_spread is not None:
            out["ink_spread"] = float(f"{self.ink_spread:.6g}")
        if self.marker_corner_sigma is not None:
            out["marker_corner_sigma"] = float(f"{self.marker_corner_sigma:.4g}")
        if self.edge_sigma_scale is not None:
            out["edge_sigma_scale"] = float(f"{self.edge_sigma_scale:.4g}")
        return out


def _fit(views: Sequence[BoardView], size: tuple[int, int], flags: int):
    obj = [v.object_points.astype(np.float32) for v in views]
    img = [v.image_points.astype(np.float32).reshape(-1, 1, 2) for v in views]
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    try:
        return cv2.calibrateCameraExtended(obj, img, size, None, None, flags=flags, criteria=criteria)
    except cv2.error as exc:
        raise CalibrationError(f"OpenCV's calibration failed on these {len(views)} views "
                               f"({str(exc).strip().splitlines()[-1][:120]}); take more views, tilted "
                               "20-45 degrees in different directions") from None


def calibrate(views: Iterable[BoardView | tuple[str, str]], image_size: tuple[int, int], spec: BoardSpec,
              distortion: int = 5, min_views: int = MIN_VIEWS) -> CalibrationResult:
    """Intrinsics from board views (``(label, reason)`` pairs are views without the board, kept for the report).

    Refuses (:class:`CalibrationError`) fewer than ``min_views`` usable views, views that all show the board at
    one tilt (normals within :data:`MIN_TILT_SPREAD_DEG`), and a focal length whose standard deviation is above
    :data:`MAX_FOCAL_STD` of its value. Views whose RMS is an outlier (:data:`OUTLIER_VIEW`) are left out once.
    """
    if min_views < 3:
        raise CalibrationError(f"min_views: expected at least 3 views (a calibration needs them), got {min_views}")
    if distortion not in DISTORTION_MODELS:
        raise CalibrationError(f"distortion: expected {', '.join(map(str, DISTORTION_MODELS))} coefficients, "
                               f"got {distortion}")
    used: list[BoardView] = []
    skipped: dict[str, str] = {}
    for view in views:
        if isinstance(view, BoardView):
            if len(view.object_points) < MIN_CORNERS:
                skipped[view.label] = f"{len(view.object_points)} corners, expected at least {MIN_CORNERS}"
            else:
                used.append(view)
        else:
            skipped[view[0]] = view[1]
    width, height = int(image_size[0]), int(image_size[1])

    def too_few(n: int) -> CalibrationError:
        why = "; ".join(f"{k}: {v}" for k, v in list(skipped.items())[:8])
        more = f" (and {len(skipped) - 8} more)" if len(skipped) > 8 else ""
        return CalibrationError(f"the board was usable in {n} views, expected at least {min_views} (more views, "
                                f"the board tilted 20-45 degrees in different directions, filling the image in turn)"
                                + (f"; skipped: {why}{more}" if why else ""))

    if len(used) < min_views:
        raise too_few(len(used))
    flags = DISTORTION_MODELS[distortion]
    rms, K, dist, rvecs, tvecs, std_in, _, per_view = _fit(used, (width, height), flags)
    per_view = np.asarray(per_view, float).ravel()
    bad = per_view > max(OUTLIER_VIEW * float(np.median(per_view)), 0.5)
    warnings: list[str] = []
    if bad.any() and len(used) - int(bad.sum()) >= min_views:
        for view, r in zip(used, per_view):
            if r > max(OUTLIER_VIEW * float(np.median(per_view)), 0.5):
                skipped[view.label] = f"reprojection RMS {r:.2f} px, over {OUTLIER_VIEW:g}x the median view's (outlier)"
        used = [v for v, b in zip(used, bad) if not b]
        rms, K, dist, rvecs, tvecs, std_in, _, per_view = _fit(used, (width, height), flags)
        per_view = np.asarray(per_view, float).ravel()
    std_in = np.asarray(std_in, float).ravel()
    rotations = [cv2.Rodrigues(r)[0] for r in rvecs]
    normals = np.array([R[:, 2] for R in rotations])
    cosines = np.clip(normals @ normals.T, -1.0, 1.0)
    spread = float(np.degrees(np.arccos(cosines.min())))
    if spread < MIN_TILT_SPREAD_DEG:
        raise CalibrationError(f"the board faces the same way in every view (normals within {spread:.1f} degrees, "
                               f"expected at least {MIN_TILT_SPREAD_DEG:g}): focal length and distance cannot be told "
                               "apart; take views with the board tilted 20-45 degrees in different directions")
    rel = std_in[:2] / np.array([K[0, 0], K[1, 1]])
    if np.any(~np.isfinite(rel)) or rel.max() > MAX_FOCAL_STD:
        raise CalibrationError(f"the views leave the focal length uncertain (fx {K[0, 0]:.1f} +- {std_in[0]:.1f} px, "
                               f"{100 * rel[0]:.1f} %, expected at most {100 * MAX_FOCAL_STD:g} %); take more views, "
                               "with the board tilted and at different distances")
    intrinsics = CameraIntrinsics(fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
                                  width=width, height=height, dist=np.asarray(dist, float).ravel()[:max(distortion, 5)])
    cells = np.zeros(COVERAGE_CELLS[::-1], bool)
    for view in used:
        u = np.clip((view.image_points[:, 0] / width * COVERAGE_CELLS[0]).astype(int), 0, COVERAGE_CELLS[0] - 1)
        v = np.clip((view.image_points[:, 1] / height * COVERAGE_CELLS[1]).astype(int), 0, COVERAGE_CELLS[1] - 1)
        cells[v, u] = True
    coverage = float(cells.mean())
    if coverage < 0.5:
        warnings.append(f"the corners covered {100 * coverage:.0f} % of the image; the distortion near the edges is "
                        "extrapolated (hold the board near the corners and edges of the image too)")
    camera_T_boards = {}
    tilts = {}
    for view, R, t, n in zip(used, rotations, tvecs, normals):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, np.asarray(t, float).ravel()
        camera_T_boards[view.label] = T
        tilts[view.label] = float(np.degrees(np.arccos(min(abs(n[2]), 1.0))))
    markers = ink_spread(used, intrinsics, camera_T_boards, spec) if spec.kind == "charuco" else None
    return CalibrationResult(intrinsics=intrinsics, rms=float(rms),
                             view_rms={v.label: float(r) for v, r in zip(used, per_view)},
                             std={k: float(s) for k, s in zip(("fx", "fy", "cx", "cy"), std_in[:4])},
                             skipped=skipped, coverage=coverage, tilt_spread_deg=spread, tilts_deg=tilts,
                             camera_T_boards=camera_T_boards, views=tuple(used),
                             ink_spread=None if markers is None else markers[0],
                             marker_corner_sigma=None if markers is None else markers[1],
                             edge_sigma_scale=None if markers is None else markers[2],
                             warnings=tuple(warnings))


def ink_spread(views: Sequence[BoardView], intrinsics: CameraIntrinsics, camera_T_boards: dict[str, np.ndarray],
               spec: BoardSpec) -> tuple[float, float, float | None] | None:
    """(ink spread m, marker corner σ px, edge σ scale): how far the markers' black squares appear shrunk at each
    edge (printed side minus apparent side, halved), and the noise of their detected corners.

    Each view's pose from the chessboard corners places every marker's printed corners; the apparent side L'
    is the one whose corners, projected, fit the detected (edge-refined) marker corners best — a linear least
    squares in L' after linearising the projection about the printed side; the median over views is the
    spread. The corners' residuals at that side, each scaled by cos(θ)^1.5 of its marker's viewing angle
    (:class:`~dbnimit.perception.camera_model.CornerNoiseModel`), give the corner σ (1.4826 · MAD); the same
    residuals each divided by its marker's edge-fit σ (:func:`~dbnimit.perception.edge_refine.edge_corners`, no
    angle scaling: the fit sees the foreshortened edges) give the edge σ scale, which turns a marker's own
    edge-fit σ into its corner σ in any later image (None when the views carry no edge fits). Both are taken
    from each marker's deformation about its centre (:func:`_deformation_sigma`). None without markers."""
    from .camera_model import CornerNoiseModel

    board = spec.opencv_board()
    id_to_index = {int(i): k for k, i in enumerate(np.asarray(board.getIds()).ravel())}
    K, dist = intrinsics.K, np.asarray(intrinsics.dist, float)
    length = float(spec.marker_length)
    power = CornerNoiseModel.angle_power
    per_view, parts, in_edge_sigmas = [], [], []
    for view in views:
        T = camera_T_boards.get(view.label)
        if T is None or len(view.marker_ids) == 0:
            continue
        rvec = cv2.Rodrigues(T[:3, :3])[0]
        num = den = 0.0
        rows = []
        fit_sigmas = view.marker_edge_sigmas if view.marker_edge_sigmas is not None else \
            np.full(len(view.marker_ids), np.nan)
        for marker_id, detected, fit_sigma in zip(view.marker_ids, view.marker_corners, fit_sigmas):
            if int(marker_id) not in id_to_index:
                continue
            B = board_T_marker_from_corners(np.asarray(board.getObjPoints()[id_to_index[int(marker_id)]]).reshape(4, 3))
            unit = marker_corner_points(1.0) @ B[:3, :3].T       # corner directions per metre of side
            centre = B[:3, 3]
            step = 1e-4
            p0 = cv2.projectPoints(centre + length * unit, rvec, T[:3, 3], K, dist)[0].reshape(-1, 2)
            p1 = cv2.projectPoints(centre + (length + step) * unit, rvec, T[:3, 3], K, dist)[0].reshape(-1, 2)
            d = (p1 - p0).ravel() / step                          # px per metre of side
            r = (np.asarray(detected, float) - p0).ravel()
            num += float(d @ r)
            den += float(d @ d)
            camera_T_marker = T @ B
            ray = -camera_T_marker[:3, 3] / np.linalg.norm(camera_T_marker[:3, 3])
            rows.append((d, r, max(float(camera_T_marker[:3, 2] @ ray), 0.1) ** power, fit_sigma))
        if den > 0:
            delta = num / den                                     # apparent = L + delta; spread = -delta / 2
            per_view.append(-0.5 * delta)
            parts.extend(((r - d * delta) * c) for d, r, c, _ in rows)
            in_edge_sigmas.extend(((r - d * delta) / s) for d, r, _, s in rows if np.isfinite(s) and s > 0)
    if not per_view:
        return None
    scale = _deformation_sigma(in_edge_sigmas) if in_edge_sigmas else None
    return float(np.median(per_view)), _deformation_sigma(parts), scale


def _robust_sigma(x: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def _deformation_sigma(residuals: Sequence[np.ndarray]) -> float:
    """σ per corner of markers' corner residuals (each (8,), u0 v0 u1 v1 ...) from their deformation about each
    marker's centre (its share of four independent corners' variance is 3/4). Not from where the markers sit: that
    part is far smaller (:class:`~dbnimit.perception.camera_model.CornerNoiseModel`'s ``translation_ratio``) and
    drowned here by the chessboard pose's and the calibration's own errors, which move neighbouring markers alike."""
    r = np.asarray(residuals, float).reshape(-1, 4, 2)
    return _robust_sigma((r - r.mean(axis=1)[:, None, :]).ravel()) * float(np.sqrt(4.0 / 3.0))


def coverage_image(result: CalibrationResult, max_width: int = 960, arrow_gain: float = 20.0) -> np.ndarray:
    """A BGR picture of the image area: each view's corners (one colour per view) and their reprojection
    residuals drawn ``arrow_gain`` times longer, the coverage cells left empty shaded red, and the figures."""
    W, H = result.intrinsics.width, result.intrinsics.height
    scale = min(1.0, max_width / W)
    w, h = int(round(W * scale)), int(round(H * scale))
    canvas = np.full((h, w, 3), 40, np.uint8)
    cells = np.zeros(COVERAGE_CELLS[::-1], bool)
    K, dist = result.intrinsics.K, result.intrinsics.dist
    rng = np.random.default_rng(0)
    for view in result.views:
        T = result.camera_T_boards[view.label]
        projected = cv2.projectPoints(view.object_points, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], K, dist)[0].reshape(-1, 2)
        colour = tuple(int(c) for c in rng.integers(90, 256, 3))
        for p, q in zip(view.image_points, projected):
            a = (int(round(p[0] * scale)), int(round(p[1] * scale)))
            b = (int(round((p[0] + arrow_gain * (p[0] - q[0])) * scale)), int(round((p[1] + arrow_gain * (p[1] - q[1])) * scale)))
            cv2.line(canvas, a, b, colour, 1, cv2.LINE_AA)
            cv2.circle(canvas, a, 2, colour, -1, cv2.LINE_AA)
            u = min(int(p[0] / W * COVERAGE_CELLS[0]), COVERAGE_CELLS[0] - 1)
            v = min(int(p[1] / H * COVERAGE_CELLS[1]), COVERAGE_CELLS[1] - 1)
            if 0 <= u and 0 <= v:
                cells[v, u] = True
    overlay = canvas.copy()
    for v in range(COVERAGE_CELLS[1]):
        for u in range(COVERAGE_CELLS[0]):
            x0, y0 = int(u * w / COVERAGE_CELLS[0]), int(v * h / COVERAGE_CELLS[1])
            x1, y1 = int((u + 1) * w / COVERAGE_CELLS[0]), int((v + 1) * h / COVERAGE_CELLS[1])
            if not cells[v, u]:
                cv2.rectangle(overlay, (x0, y0), (x1, y1), (0, 0, 160), -1)
            cv2.rectangle(canvas, (x0, y0), (x1, y1), (90, 90, 90), 1)
    canvas = cv2.addWeighted(overlay, 0.35, canvas, 0.65, 0)
    text = (f"{len(result.views)} views, RMS {result.rms:.3f} px, coverage {100 * result.coverage:.0f} %, "
            f"tilts spread {result.tilt_spread_deg:.0f} deg; residuals x{arrow_gain:g}")
    cv2.putText(canvas, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return canvas

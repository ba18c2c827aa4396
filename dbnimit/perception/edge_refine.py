"""Marker corners from fitted edge lines: sub-pixel corners without the inward bias of cornerSubPix.

On small markers (a module of ~4 px, as at 480x360 and ~1 m) ``cv2.cornerSubPix`` (ArUco's
CORNER_REFINE_SUBPIX) leaves the corners about 0.2 px inside the black square: the detected
marker is ~1.5 % too small and its pose ~1.5 % too far along the viewing ray (measured on the
demonstrator's renders, docs/perception.md "Corner refinement"). Here each side of the black
square is located where the intensity crosses halfway between the black border and the white
quiet zone, sampled across the edge along its middle part; a line is fitted to those points
and the corners are the intersections of neighbouring lines.

The scatter of the edge points about their lines also says how well the corners are located in this very
image (:func:`edge_corners`): noise, blur and a smeared print widen it, a long sharp edge narrows it.

Through a distorting lens a marker's edges are curved in the image, and a straight line through the middle of a
curved edge misses its ends: with the camera's intrinsics the edge points are undistorted before the lines are
fitted and the corners distorted back (a 30 px marker near the border of a k1 = -0.28 lens is off by ~0.1 px
otherwise, several times its corner noise).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["refine_corners_by_edges", "edge_corners"]

MIN_CONTRAST = 20.0      # grey levels between the black border and the quiet zone for an edge sample to count
MAX_SHIFT = 2.0          # px: a refined corner farther than this from the initial one is rejected (keep the initial)


def refine_corners_by_edges(gray: np.ndarray, corners: np.ndarray, cells: int, passes: int = 2,
                            lens: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Corners (4, 2) of a marker whose black square is ``cells`` modules wide (data bits + border),
    refined by intersecting lines fitted to its four edges; the input corners when a fit fails.

    Needs a light quiet zone of at least one module around the black square (the printed margin).
    Pass ``gray`` as float32 when refining many markers of one image (it is converted otherwise).
    ``lens``: the camera matrix K (3, 3) and distortion coefficients; the lines are then fitted to the undistorted
    edge points.
    """
    return edge_corners(gray, corners, cells, passes, lens)[0]


class _Lens:
    """Pixels to the undistorted image of the same camera matrix and back."""

    def __init__(self, K: np.ndarray, dist: np.ndarray) -> None:
        self.K = np.asarray(K, float)
        self.dist = np.asarray(dist, float).ravel()

    def undistort(self, points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, float).reshape(-1, 1, 2)
        return cv2.undistortPoints(pts, self.K, self.dist, P=self.K).reshape(-1, 2)

    def distort(self, points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, float).reshape(-1, 2)
        normalised = np.c_[(pts - self.K[:2, 2]) / [self.K[0, 0], self.K[1, 1]], np.ones(len(pts))]
        return cv2.projectPoints(normalised, np.zeros(3), np.zeros(3), self.K, self.dist)[0].reshape(-1, 2)


def edge_corners(gray: np.ndarray, corners: np.ndarray, cells: int, passes: int = 2,
                 lens: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, float | None]:
    """(corners (4, 2), corner σ px or None) as :func:`refine_corners_by_edges`, with the per-axis RMS σ of the
    refined corners the edge fits imply: each line's points scatter σ_e about it, so its offset at a corner
    ``s`` px from the points' mean has variance σ_e² (1/N + s²/Σs_i²); a corner's two lines add, divided by the
    sine² of their angle. None when the input corners are kept (no fit). With ``lens`` (K, distortion) the lines and
    that σ are those of the undistorted edge points, the corners distorted back."""
    gray = gray if gray.dtype == np.float32 else gray.astype(np.float32)
    initial = np.asarray(corners, float).reshape(4, 2)
    warp = _Lens(*lens) if lens is not None and np.any(np.asarray(lens[1], float) != 0) else None
    refined = initial
    lines = []
    for _ in range(passes):
        lines = [_fit_edge(gray, refined[i], refined[(i + 1) % 4], refined.mean(axis=0), cells, warp)
                 for i in range(4)]
        if any(line is None for line in lines):
            return initial, None
        points = [_intersect(lines[i - 1], lines[i]) for i in range(4)]
        if any(p is None for p in points):
            return initial, None
        refined = np.array(points) if warp is None else warp.distort(np.array(points))
    if np.max(np.linalg.norm(refined - initial, axis=1)) > MAX_SHIFT:
        return initial, None
    variances = []
    for i, corner in enumerate(refined if warp is None else warp.undistort(refined)):
        a, b = lines[i - 1], lines[i]
        sine = abs(a[1][0] * b[1][1] - a[1][1] * b[1][0])
        variances.append((_offset_variance(a, corner) + _offset_variance(b, corner)) / (2.0 * max(sine, 0.2) ** 2))
    return refined, float(np.sqrt(np.mean(variances)))


def _offset_variance(line: tuple, point: np.ndarray) -> float:
    """px²: variance of the fitted line's normal offset at ``point`` (its position along the line), from the
    scatter of the line's points about it."""
    mean, direction, points = line
    along = (points - mean) @ direction
    across = (points - mean) @ np.array([-direction[1], direction[0]])
    scatter2 = float(np.sum(across ** 2)) / max(len(points) - 2, 1)
    s = float((point - mean) @ direction)
    return scatter2 * (1.0 / len(points) + s ** 2 / max(float(np.sum(along ** 2)), 1e-9))


def _fit_edge(gray: np.ndarray, a: np.ndarray, b: np.ndarray, centre: np.ndarray, cells: int,
              warp: _Lens | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(point, unit direction, the fitted edge points (n, 2)) of the edge from corner a to corner b, or None without
    enough contrast; with ``warp`` the points are undistorted before the fit (line and points in the undistorted
    image)."""
    side = b - a
    length = float(np.linalg.norm(side))
    if length < 2.0:
        return None
    direction = side / length
    outward = np.array([-direction[1], direction[0]])
    if outward @ (centre - a) > 0:
        outward = -outward
    reach = 0.8 * length / cells                      # stay inside the black border and the quiet zone
    ts = np.linspace(0.12, 0.88, int(np.clip(length, 8, 64)))   # the middle of the side, clear of the corners
    offsets = np.linspace(-reach, reach, int(np.clip(np.ceil(2.0 * reach / 0.1), 8, 80)) + 1)
    samples = a + ts[:, None, None] * side + offsets[None, :, None] * outward
    profiles = _bilinear(gray, samples)
    third = len(offsets) // 3
    dark = np.median(profiles[:, :third], axis=1)
    light = np.median(profiles[:, -third:], axis=1)
    level = 0.5 * (dark + light)
    above = profiles >= level[:, None]
    k = np.argmax(above, axis=1)                       # first sample at or above the half level
    ok = (light - dark >= MIN_CONTRAST) & above.any(axis=1) & (k > 0)
    if np.count_nonzero(ok) < 3:
        return None
    rows, k = np.flatnonzero(ok), k[ok]
    before, after = profiles[rows, k - 1], profiles[rows, k]
    fraction = (level[rows] - before) / (after - before)
    crossing = offsets[k - 1] + fraction * (offsets[k] - offsets[k - 1])
    points = a + ts[rows, None] * side + crossing[:, None] * outward
    if warp is not None:
        points = warp.undistort(points)
    mean = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - mean)
    return mean, vt[0], points


def _intersect(line_a, line_b) -> np.ndarray | None:
    (p, d), (q, e) = line_a[:2], line_b[:2]
    A = np.column_stack([d, -e])
    if abs(np.linalg.det(A)) < 1e-6:
        return None
    s = np.linalg.solve(A, q - p)
    return p + s[0] * d


def _bilinear(gray: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinear values (R, C) of the float32 image at (R, C, 2) pixel coordinates (u, v), pixel centres at integers."""
    map_x = np.ascontiguousarray(points[..., 0], dtype=np.float32)
    map_y = np.ascontiguousarray(points[..., 1], dtype=np.float32)
    return cv2.remap(gray, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

"""Synthetic camera images of planar markers with exact ground truth (for tests and benchmarks).

Each marker (black square plus white margin) is warped into the image by the homography its
pose induces through an ideal pinhole camera (no distortion), painted far to near, at 2x
supersampling then area-downsampled so edges are anti-aliased like a real sensor's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from .camera_model import CameraIntrinsics
from .markers import generate_marker_image

if TYPE_CHECKING:
    from .boards import BoardSpec
    from .compounds import Compound

__all__ = ["look_at", "render_markers", "render_compounds", "hal_compound_poses", "render_board"]


def look_at(camera_position: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """``world_T_camera`` (4x4, OpenCV convention: z towards ``target``, y down) for a camera at ``camera_position``."""
    eye = np.asarray(camera_position, float)
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:  # looking along `up`: pick any perpendicular
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def render_markers(intrinsics: CameraIntrinsics, camera_T_markers: Sequence[np.ndarray], marker_ids: Sequence[int],
                   dictionary: cv2.aruco.Dictionary, marker_length: float | Sequence[float], background: int = 160,
                   margin: float = 0.25, noise_std: float = 0.0, rng: np.random.Generator | None = None,
                   supersample: int = 2) -> np.ndarray:
    """Grey uint8 image (height, width) of the given markers; markers facing away or behind the camera are skipped."""
    s = int(supersample)
    W, H = intrinsics.width * s, intrinsics.height * s
    K = intrinsics.K.copy()
    K[0, 0] *= s
    K[1, 1] *= s
    K[0, 2] = (K[0, 2] + 0.5) * s - 0.5
    K[1, 2] = (K[1, 2] + 0.5) * s - 0.5
    lengths = np.broadcast_to(np.asarray(marker_length, float), (len(marker_ids),))
    canvas = np.full((H, W), float(background), dtype=np.float32)
    order = sorted(range(len(marker_ids)), key=lambda i: -float(np.asarray(camera_T_markers[i])[2, 3]))
    for i in order:
        T = np.asarray(camera_T_markers[i], float)
        to_camera = -T[:3, 3]
        if T[2, 3] <= 0 or T[:3, 2] @ to_camera <= 0:
            continue
        half = 0.5 * lengths[i] * (1.0 + 2.0 * margin)
        face = np.array([[-half, half, 0.0], [half, half, 0.0], [half, -half, 0.0], [-half, -half, 0.0]])
        cam = face @ T[:3, :3].T + T[:3, 3]
        if np.any(cam[:, 2] <= 1e-3):
            continue
        pix = cam @ K.T
        dst = (pix[:, :2] / pix[:, 2:3]).astype(np.float32)
        side = int(np.clip(np.max(np.ptp(dst, axis=0)) / (1.0 + 2.0 * margin), 24, 1200))
        marker = generate_marker_image(dictionary, int(marker_ids[i]), side, margin).astype(np.float32)
        n = marker.shape[0]
        src = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]], dtype=np.float32)
        Hm = cv2.getPerspectiveTransform(src, dst)
        warped = cv2.warpPerspective(marker, Hm, (W, H), flags=cv2.INTER_LINEAR, borderValue=0.0)
        mask = cv2.warpPerspective(np.ones_like(marker), Hm, (W, H), flags=cv2.INTER_LINEAR, borderValue=0.0)
        canvas = canvas * (1.0 - mask) + warped * mask
    image = cv2.resize(canvas, (intrinsics.width, intrinsics.height), interpolation=cv2.INTER_AREA) if s > 1 else canvas
    if noise_std > 0:
        rng = np.random.default_rng() if rng is None else rng
        image = image + rng.normal(0.0, noise_std, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def render_compounds(intrinsics: CameraIntrinsics, world_T_camera: np.ndarray,
                     placed: Sequence[tuple["Compound", np.ndarray]], dictionary: cv2.aruco.Dictionary,
                     default_length: float = 0.05, **options) -> np.ndarray:
    """Image of compounds placed at ``world_T_compound`` poses, seen from ``world_T_camera`` (see :func:`render_markers`)."""
    camera_T_world = np.linalg.inv(np.asarray(world_T_camera, float))
    poses, ids, lengths = [], [], []
    for compound, world_T_compound in placed:
        for marker_id, compound_T_marker in compound.compound_T_markers.items():
            poses.append(camera_T_world @ world_T_compound @ compound_T_marker)
            ids.append(marker_id)
            lengths.append(compound.marker_lengths.get(marker_id, default_length))
    return render_markers(intrinsics, poses, ids, dictionary, lengths, **options)


def hal_compound_poses(q: np.ndarray, world_T_shoulder: np.ndarray, upper_length: float = 0.30,
                       fore_length: float = 0.35) -> dict[str, np.ndarray]:
    """World poses (T, 4, 4) of the upper-arm, forearm and hand compounds of a HAL arm at joint angles (T, 6).

    Segments extend along their frame's +x; the upper-arm and forearm compounds sit at the middle
    of their segment, the hand compound at the forearm's tip with the forearm's orientation.
    """
    from .hal_joints import hal_segment_rotations

    q = np.atleast_2d(np.asarray(q, float))
    world_T_shoulder = np.asarray(world_T_shoulder, float)
    torso = Rotation.from_matrix(np.broadcast_to(world_T_shoulder[:3, :3], (q.shape[0], 3, 3)))
    R_upper, R_fore = hal_segment_rotations(q, torso)
    Ru, Rf = R_upper.as_matrix(), R_fore.as_matrix()
    shoulder = world_T_shoulder[:3, 3]
    elbow = shoulder + upper_length * Ru[:, :, 0]
    out = {}
    for name, R, p in (("upper_arm", Ru, shoulder + 0.5 * upper_length * Ru[:, :, 0]),
                       ("forearm", Rf, elbow + 0.5 * fore_length * Rf[:, :, 0]),
                       ("hand", Rf, elbow + fore_length * Rf[:, :, 0])):
        T = np.tile(np.eye(4), (q.shape[0], 1, 1))
        T[:, :3, :3] = R
        T[:, :3, 3] = p
        out[name] = T
    return out


def render_board(intrinsics: CameraIntrinsics, camera_T_board: np.ndarray, spec: "BoardSpec", background: int = 120,
                 ink_spread: float = 0.0, blur_px: float = 0.0, noise_std: float = 0.0,
                 rng: np.random.Generator | None = None, texel: float = 2e-4, supersample: int = 2,
                 margin_squares: float = 0.6, motion_px: float = 0.0, motion_angle: float = 0.0) -> np.ndarray:
    """Grey uint8 image of a printed board (:class:`~dbnimit.perception.boards.BoardSpec`) at ``camera_T_board``
    (OpenCV's board frame), through the intrinsics *with* their lens distortion: every (supersampled) pixel's
    ray is undistorted, met with the board plane and the print sampled there.

    ``ink_spread`` (m) grows the print's white into every black edge by that much (a real printer's spread);
    ``blur_px`` is a Gaussian defocus (σ in pixels), ``motion_px`` the length (pixels) of a straight motion blur
    at ``motion_angle`` (rad; a hand-held exposure), ``noise_std`` grey-level sensor noise. ``texel`` is the
    print's resolution (m); ink spread is rounded to whole texels."""
    unit = spec.square_length if spec.kind != "grid" else spec.marker_length + spec.separation
    px_per_square = max(int(round(unit / texel)), 4)
    texel = unit / px_per_square
    texture = spec.image(px_per_square, margin_squares)
    spread = int(round(ink_spread / texel))
    if spread > 0:
        texture = cv2.dilate(texture, np.ones((2 * spread + 1, 2 * spread + 1), np.uint8))
    pad = int(round(margin_squares * px_per_square))
    s = int(supersample)
    W, H = intrinsics.width * s, intrinsics.height * s
    rays = _pixel_rays(intrinsics, s)
    T = np.asarray(camera_T_board, float)
    R, t = T[:3, :3], T[:3, 3]
    centre = -R.T @ t
    directions = np.column_stack([rays, np.ones(len(rays))]) @ R      # R^T r for every ray
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = -centre[2] / directions[:, 2]
    points = centre[:2] + lam[:, None] * directions[:, :2]
    map_x = (points[:, 0] / texel + pad - 0.5).reshape(H, W).astype(np.float32)
    map_y = (points[:, 1] / texel + pad - 0.5).reshape(H, W).astype(np.float32)
    behind = (lam <= 0).reshape(H, W)
    map_x[behind] = -1e6
    canvas = cv2.remap(texture.astype(np.float32), map_x, map_y, cv2.INTER_AREA if s > 2 else cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=float(background))
    image = cv2.resize(canvas, (intrinsics.width, intrinsics.height), interpolation=cv2.INTER_AREA) if s > 1 else canvas
    if blur_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_px)
    if motion_px > 0:
        n = int(np.ceil(motion_px)) * 2 + 1
        kernel = np.zeros((n, n), np.float32)
        c = n // 2
        for a in np.linspace(-0.5, 0.5, 4 * n):
            kernel[int(round(c + a * motion_px * np.sin(motion_angle))), int(round(c + a * motion_px * np.cos(motion_angle)))] += 1
        image = cv2.filter2D(image, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REPLICATE)
    if noise_std > 0:
        rng = np.random.default_rng() if rng is None else rng
        image = image + rng.normal(0.0, noise_std, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


_RAYS: dict[tuple, np.ndarray] = {}


def _pixel_rays(intrinsics: CameraIntrinsics, supersample: int, step: int = 8) -> np.ndarray:
    """(H·s·W·s, 2) normalised undistorted ray of every supersampled pixel's centre, row by row: exact
    (iterated ``cv2.undistortPoints``) on a grid every ``step`` pixels, cubic interpolation between (the
    distortion is smooth; interpolation error well below 1e-3 px)."""
    from scipy.ndimage import map_coordinates

    key = (intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, intrinsics.width, intrinsics.height,
           tuple(np.asarray(intrinsics.dist, float)), int(supersample), step)
    if key in _RAYS:
        return _RAYS[key]
    if len(_RAYS) > 4:
        _RAYS.clear()
    s = int(supersample)
    W, H = intrinsics.width * s, intrinsics.height * s
    nx, ny = W // step + 2, H // step + 2
    gx, gy = np.meshgrid(np.arange(nx) * step, np.arange(ny) * step)
    nodes = np.stack([(gx.ravel() + 0.5) / s - 0.5, (gy.ravel() + 0.5) / s - 0.5], axis=1).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
    node_rays = cv2.undistortPoints(nodes.astype(np.float64), intrinsics.K, np.asarray(intrinsics.dist, float),
                                    criteria=criteria).reshape(ny, nx, 2)
    uu, vv = np.meshgrid(np.arange(W) / step, np.arange(H) / step)
    coords = np.stack([vv.ravel(), uu.ravel()])
    rays = np.column_stack([map_coordinates(node_rays[:, :, i], coords, order=3, mode="nearest") for i in (0, 1)])
    _RAYS[key] = rays
    return rays

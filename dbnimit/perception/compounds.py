"""Marker compounds: rigid sets of markers on one body, and the fusion of their estimates (thesis §4.1.3).

A compound (a cube of markers around the forearm, the markers on a mug) has its own frame, the
frame of the body it is attached to; each marker has a fixed ``compound_T_marker``. Every visible
marker yields an estimate ``world_T_compound = world_T_marker @ inv(compound_T_marker)``; several
are fused by a weighted mean of positions (the thesis's lerp) and a weighted rotation mean (its
slerp; for two rotations the weighted chordal mean lies on the slerp geodesic between them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..poses import invert_transform, matrix_to_pose, pose_to_matrix
from .camera_model import CameraIntrinsics, CornerNoiseModel, MarkerNoiseModel
from .markers import MarkerDetection, marker_corner_points

__all__ = ["Compound", "CompoundObservation", "box_compound", "face_T_marker", "fuse_poses", "observe_compound",
           "compound_pnp", "JointPose", "OUTLIER_PX"]

_FACE_NORMALS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}


@dataclass(frozen=True)
class Compound:
    """A named rigid set of markers: id -> ``compound_T_marker`` (4x4) and id -> side length (m)."""

    name: str
    compound_T_markers: dict[int, np.ndarray]
    marker_lengths: dict[int, float] = field(default_factory=dict)

    @property
    def marker_ids(self) -> list[int]:
        """The ids of this compound's markers, sorted."""
        return sorted(self.compound_T_markers)


def face_T_marker(face: str, half_extents: Sequence[float]) -> np.ndarray:
    """Pose of a marker centred on a box face (``"+x"``, ..., ``"-z"``) with z along the outward normal.

    The marker's y axis points along the box's +z (for the ±z faces along +x), so a marker on a
    side face of an upright box reads upright.
    """
    if face not in _FACE_NORMALS:
        raise ConfigError(f"box face {face!r}: expected one of {', '.join(_FACE_NORMALS)}")
    z = np.array(_FACE_NORMALS[face], float)
    y = np.array([1.0, 0.0, 0.0]) if abs(z[2]) > 0.5 else np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = z * np.abs(np.asarray(half_extents, float))
    return T


def box_compound(name: str, faces: dict[str, int], half_extents: Sequence[float],
                 marker_length: float | None = None) -> Compound:
    """A compound of markers on the faces of a box centred on the body frame (e.g. a cube around a forearm)."""
    transforms = {int(marker_id): face_T_marker(face, half_extents) for face, marker_id in faces.items()}
    lengths = {} if marker_length is None else {i: float(marker_length) for i in transforms}
    return Compound(name, transforms, lengths)


@dataclass(frozen=True)
class CompoundObservation:
    """A compound's fused pose in one frame, its per-axis standard deviations and the markers used."""

    name: str
    position: np.ndarray        # (3,)
    quat: np.ndarray            # (4,) xyzw
    sigma_position: float       # m
    sigma_rotation: float       # rad
    marker_ids: tuple[int, ...]
    alternative_position: np.ndarray | None = None  # the planar-ambiguity twin of a single-marker estimate
    alternative_quat: np.ndarray | None = None
    ambiguous: bool = False     # a lone marker whose two IPPE solutions its corners cannot tell apart (flips)
    position_covariance: np.ndarray | None = None   # (3, 3) m², world frame: the joint pose's, under a corner model

    @property
    def world_T_compound(self) -> np.ndarray:
        """The fused pose as a 4x4 transform."""
        return pose_to_matrix(self.position, self.quat)


def fuse_poses(positions: np.ndarray, quats: np.ndarray, position_weights: np.ndarray,
               rotation_weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean (3,) of positions (k, 3) and weighted rotation mean (4,) xyzw of quats (k, 4).

    With two estimates and weights (w, 1 - w) this is the thesis's lerp/slerp fusion (§4.1.3).
    """
    positions = np.asarray(positions, float)
    wp = np.asarray(position_weights, float)
    wr = wp if rotation_weights is None else np.asarray(rotation_weights, float)
    if positions.ndim != 2 or positions.shape[0] == 0 or np.any(wp < 0) or wp.sum() <= 0 or wr.sum() <= 0:
        raise ValueError("fuse_poses: expected k >= 1 poses with non-negative weights that do not all vanish")
    p = (wp[:, None] * positions).sum(axis=0) / wp.sum()
    q = Rotation.from_quat(np.asarray(quats, float)).mean(weights=wr).as_quat()
    return p, q


CONSENSUS_CAP = 0.35
"""rad: a marker disagreeing with a candidate orientation by more than this counts as this much (robust score)."""
ALTERNATIVE_MARGIN = 0.35
"""rad: a second consensus whose score is within this of the best one is carried as the alternative."""
DISTINCT = np.radians(10.0)
"""Two candidate orientations closer than this are the same branch."""


def _consensus(candidates: list[list[np.ndarray]]) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    """Per marker the IPPE option agreeing with the best-supported orientation, and (if one is nearly as well
    supported and differs by > 10°) the options agreeing with the runner-up.

    Every option of every marker is a candidate compound orientation; its score is the sum over markers of
    the angle to that marker's nearest option, capped at :data:`CONSENSUS_CAP` (one wrong marker cannot
    outvote the rest). The least ambiguous marker alone can be the flipped one, so it is not trusted alone.
    """
    rots = [[Rotation.from_matrix(T[:3, :3]) for T in opts] for opts in candidates]
    flat = [r for opts in rots for r in opts]

    def nearest(ref: Rotation) -> tuple[float, list[int]]:
        picks, score = [], 0.0
        for opts in rots:
            angles = [(ref.inv() * r).magnitude() for r in opts]
            k = int(np.argmin(angles))
            picks.append(k)
            score += min(angles[k], CONSENSUS_CAP)
        return score, picks

    scored = sorted((nearest(ref) + (ref,) for ref in flat), key=lambda item: item[0])
    best_score, best_picks, best_ref = scored[0]
    chosen = [opts[k] for opts, k in zip(candidates, best_picks)]
    for score, picks, ref in scored[1:]:
        if score > best_score + ALTERNATIVE_MARGIN:
            break
        if (best_ref.inv() * ref).magnitude() > DISTINCT and picks != best_picks:
            return chosen, [opts[k] for opts, k in zip(candidates, picks)]
    return chosen, None


OUTLIER_PX = 0.5
"""px: the outlier threshold never falls below this (RMS of a marker's corners), however sharp the image."""
OUTLIER_SIGMAS = 3.0
"""A marker is an outlier when its corners' RMS residual exceeds this many robust corner-noise sigmas."""
OUTLIER_CHI2 = 26.1
"""χ²(8 dof) at 0.999: the squared Mahalanobis length of a marker's 8 corner residuals, predicted from the others'
pose, beyond which it is an outlier (few markers)."""
LEAVE_ONE_OUT = 6
"""Up to this many markers the outlier is found by fitting all the others (a heavy wrong marker pulls the joint fit
onto itself); beyond, one marker's pull is small and the largest residual names it."""
CORNER_SIGMA_FLOOR = 0.05
"""px: the corner noise a pose covariance assumes at least (a sub-pixel fit's residual is never the whole error)."""


@dataclass(frozen=True)
class JointPose:
    """The result of :func:`compound_pnp`: the pose, the markers kept and dropped, the corner noise measured
    from the residuals and the pose's per-axis standard deviations from it."""

    world_T_compound: np.ndarray
    marker_ids: list[int]
    dropped: list[int]
    corner_sigma: float          # px: robust scale (1.4826 MAD) of the weighted corner residuals
    sigma_position: float        # m, RMS per-axis, from the PnP's covariance at that corner noise
    sigma_rotation: float        # rad
    position_covariance: np.ndarray | None = None   # (3, 3) m², world frame; sigma_position² = its trace / 3


def compound_pnp(compound: Compound, detections: Sequence[MarkerDetection], intrinsics: CameraIntrinsics,
                 world_T_compound: np.ndarray, corner_noise: CornerNoiseModel | None = None) -> JointPose | None:
    """The compound's pose from all its visible markers' corners at once, the ids kept and its uncertainty.

    One weighted Levenberg–Marquardt PnP (``scipy.optimize.least_squares`` over ``cv2.projectPoints`` and its
    Jacobian) over the 4·k corners in the compound frame, started at the fused per-marker pose
    ``world_T_compound``. Markers on different faces of a box are not coplanar, so the joint pose has no
    planar (IPPE) twin and its depth is constrained by the spread of all markers rather than by one marker's
    size. A marker's corners are weighted by cos³ of its viewing angle (pixel σ ∝ 1 / cos³θ): a marker seen
    at a grazing angle is a thin sliver whose corners sit 1–1.5 px off where face-on ones sit 0.1–0.2 px
    (docs/perception.md).

    Outlier test scaled to the image: the corner noise σ is the robust scale (1.4826 · median absolute value)
    of the weighted corner residuals, and a marker whose corners' RMS exceeds :data:`OUTLIER_SIGMAS` σ (and
    :data:`OUTLIER_PX`) is dropped — the one the others' pose reprojects worst (up to :data:`LEAVE_ONE_OUT`
    markers), else the worst one — and the pose solved again. At most a minority is ever dropped: a majority
    that still disagrees keeps its pose. Two markers that disagree give ``None`` (nothing says which is
    wrong). The pose's σ is its covariance σ² (JᵀWJ)⁻¹ at the measured corner noise σ; with ``corner_noise``
    (each marker's corner σ from :class:`CornerNoiseModel`) the sandwich (JᵀWJ)⁻¹ JᵀWΣWJ (JᵀWJ)⁻¹ of the
    weighted fit under that noise instead, plus the calibration's own term (d σ_f along the ray, d σ_c across it);
    ``JointPose.position_covariance`` is that 3 × 3 covariance in the world frame (a board's is long along the ray,
    which the per-axis ``sigma_position`` — its trace over 3, square-rooted — does not say).
    """
    import cv2
    from scipy.optimize import least_squares

    world_T_camera = detections[0].world_T_marker @ invert_transform(detections[0].camera_T_marker)
    guess = invert_transform(world_T_camera) @ np.asarray(world_T_compound, dtype=float)
    x0 = np.r_[cv2.Rodrigues(guess[:3, :3])[0].ravel(), guess[:3, 3]]
    K, dist = intrinsics.K, np.asarray(intrinsics.dist, dtype=float)

    def corners_of(d: MarkerDetection) -> np.ndarray:
        T = compound.compound_T_markers[d.marker_id]
        return (T[:3, :3] @ marker_corner_points(d.marker_length).T).T + T[:3, 3]

    def weights_of(dets: Sequence[MarkerDetection]) -> np.ndarray:
        return np.repeat([max(d.cos_angle, 0.05) ** 3 for d in dets], 8)   # 4 corners × (u, v) per marker

    def residuals(x: np.ndarray, dets: Sequence[MarkerDetection]) -> np.ndarray:
        """(k, 8) weighted corner residuals (px) of each marker."""
        projected = cv2.projectPoints(np.concatenate([corners_of(d) for d in dets]), x[:3], x[3:], K, dist)[0]
        pixels = np.concatenate([d.corners for d in dets]).reshape(-1)
        return (weights_of(dets) * (projected.reshape(-1) - pixels)).reshape(len(dets), 8)

    def marker_rms(r: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean(np.sum(r.reshape(len(r), 4, 2) ** 2, axis=2), axis=1))

    def jacobian_of(x: np.ndarray, dets: Sequence[MarkerDetection]) -> np.ndarray:
        points = np.concatenate([corners_of(d) for d in dets])
        return weights_of(dets)[:, None] * cv2.projectPoints(points, x[:3], x[3:], K, dist)[1][:, :6]

    def fit(dets: Sequence[MarkerDetection]) -> tuple[np.ndarray, np.ndarray]:
        points = np.concatenate([corners_of(d) for d in dets])
        pixels = np.concatenate([d.corners for d in dets]).astype(float).reshape(-1)
        weights = weights_of(dets)

        def residual(x: np.ndarray) -> np.ndarray:
            return weights * (cv2.projectPoints(points, x[:3], x[3:], K, dist)[0].reshape(-1) - pixels)

        def jacobian(x: np.ndarray) -> np.ndarray:
            return weights[:, None] * cv2.projectPoints(points, x[:3], x[3:], K, dist)[1][:, :6]

        x = least_squares(residual, x0, jac=jacobian, method="lm").x
        return x, jacobian(x)

    def scale(r: np.ndarray) -> float:
        n = r.size
        return 1.4826 * float(np.median(np.abs(r))) * np.sqrt(n / max(n - 6, 1))

    def result(x: np.ndarray, J: np.ndarray, sigma: float) -> JointPose:
        from .so3 import left_jacobian as _left_jacobian

        camera_T_compound = np.eye(4)
        camera_T_compound[:3, :3] = cv2.Rodrigues(x[:3])[0]
        camera_T_compound[:3, 3] = x[3:]
        try:
            if corner_noise is None:
                cov = max(sigma, CORNER_SIGMA_FLOOR) ** 2 * np.linalg.inv(J.T @ J)
            else:       # J is already weighted (W^1/2 J); Σ^1/2 per row from the corner model
                # each marker's block of the corner covariance: its σ² times κ² P_t + P_d (its corners move
                # together less than they deform, CornerNoiseModel)
                s_c = np.array([corner_noise.corner_px(d.cos_angle, d.corner_sigma) for d in kept])
                w = np.array([max(d.cos_angle, 0.05) ** 3 for d in kept])
                A = np.linalg.inv(J.T @ J)
                blocks = J.reshape(len(kept), 8, 6)
                M = corner_noise.marker_corner_covariance()
                middle = np.einsum("k,kia,ij,kjb->ab", (w * s_c) ** 2, blocks, M, blocks)
                cov = A @ middle @ A
        except np.linalg.LinAlgError:
            cov = np.full((6, 6), np.inf)
        Jl = _left_jacobian(x[:3])      # the rotation error exp(δθ) R = exp(rvec + δ): δθ = J_l(rvec) δ
        cov_r = Jl @ cov[:3, :3] @ Jl.T
        cov_t = cov[3:, 3:]
        if corner_noise is not None:    # the calibration's own uncertainty: d σ_f along the ray, d σ_c across it
            ray = x[3:] / max(float(np.linalg.norm(x[3:])), 1e-9)
            along = np.outer(ray, ray)
            d2 = float(x[3:] @ x[3:])
            cov_t = cov_t + d2 * (corner_noise.focal_sigma ** 2 * along
                                  + corner_noise.principal_sigma ** 2 * (np.eye(3) - along))
        R_wc = world_T_camera[:3, :3]
        return JointPose(world_T_camera @ camera_T_compound, [d.marker_id for d in kept], dropped, sigma,
                         float(np.sqrt(max(np.trace(cov_t), 0.0) / 3.0)), float(np.sqrt(np.trace(cov_r) / 3.0)),
                         R_wc @ cov_t @ R_wc.T)

    kept = list(detections)
    least = (len(kept) + 1) // 2            # never fewer than half of the markers seen
    dropped: list[int] = []
    while len(kept) >= 2:
        x, J = fit(kept)
        r = residuals(x, kept)
        sigma = scale(r)
        if len(kept) == 2:
            # two markers share any misfit: judge it against the corner noise of their own (IPPE) fits
            own = np.sqrt(2.0) * float(np.median([d.reprojection_error for d in kept]))
            if marker_rms(r).max() > max(OUTLIER_SIGMAS * own, 2 * OUTLIER_PX):
                return None          # two markers that disagree: nothing says which one is wrong
            return result(x, J, sigma)
        if len(kept) <= LEAVE_ONE_OUT:
            # few markers: a wrong one pulls the joint fit onto itself and inflates every residual, so each marker
            # is judged against the pose and the corner noise of all the others
            ratios = []
            for i in range(len(kept)):
                others = kept[:i] + kept[i + 1:]
                xi, Ji = fit(others)
                sigma_i = max(scale(residuals(xi, others)), CORNER_SIGMA_FLOOR)
                ri = residuals(xi, [kept[i]])
                # the deleted residual's covariance: the corner noise plus the others' pose uncertainty
                Jm = jacobian_of(xi, [kept[i]])
                S = sigma_i ** 2 * (Jm @ np.linalg.pinv(Ji.T @ Ji) @ Jm.T + np.eye(8))
                d2 = float(ri.ravel() @ np.linalg.solve(S, ri.ravel()))
                ratios.append(d2 / OUTLIER_CHI2 if marker_rms(ri)[0] > OUTLIER_PX else 0.0)
            worst = int(np.argmax(ratios))
            bad = ratios[worst] > 1.0
        else:
            rms = marker_rms(r)
            worst = int(np.argmax(rms))
            bad = rms[worst] > max(OUTLIER_SIGMAS * sigma, OUTLIER_PX)
        if not bad or len(kept) - 1 < least:
            return result(x, J, sigma)
        dropped.append(kept.pop(worst).marker_id)
    return None


def observe_compound(compound: Compound, detections: Iterable[MarkerDetection],
                     noise: "MarkerNoiseModel | CornerNoiseModel | None" = None, weighting: str = "noise",
                     intrinsics: CameraIntrinsics | None = None) -> CompoundObservation | None:
    """Fuse the detections of ``compound``'s markers into one compound pose, or ``None`` if none is visible.

    ``weighting="noise"`` weights each marker by its inverse variance from the noise model
    (distance and viewing angle); ``"visibility"`` by the thesis's visibility (cosine of the viewing
    angle). Fused sigmas combine the markers' as independent estimates: 1 / sqrt(sum 1 / sigma^2).
    With several markers each one's IPPE solution is the one agreeing with the consensus orientation
    (:func:`_consensus`: the best-supported of all markers' options, not the least ambiguous marker alone); a
    single-marker observation carries the other solution as its alternative (the tracker chooses the branch
    consistent over time, :mod:`.flips`). With the camera's ``intrinsics`` and ≥ 2 markers the fused pose is
    then refined by one PnP over all their corners (:func:`compound_pnp`, which also drops outlier markers).
    """
    if weighting not in ("noise", "visibility"):
        raise ConfigError(f"weighting {weighting!r}: expected 'noise' or 'visibility'")
    noise = MarkerNoiseModel() if noise is None else noise
    own = [d for d in detections if d.marker_id in compound.compound_T_markers]
    if not own:
        return None
    candidates = []  # per marker: the compound pose from its best and (if any) its alternative IPPE solution
    for det in own:
        marker_T_compound = invert_transform(compound.compound_T_markers[det.marker_id])
        options = [det.world_T_marker @ marker_T_compound]
        if det.alternative_world_T_marker is not None:
            options.append(det.alternative_world_T_marker @ marker_T_compound)
        candidates.append(options)
    if len(own) > 1:
        # the runner-up consensus is not carried as an alternative: with it the branch choice over time put the
        # hand of tests/test_perception.py's 8-frame recording 4.7 cm off (median, 3 cm allowed)
        chosen, _ = _consensus(candidates)
    else:
        chosen = [candidates[0][0]]
    sig_p, sig_r, vis = [], [], []
    corner_model = isinstance(noise, CornerNoiseModel)
    if corner_model and intrinsics is None:
        raise ConfigError("observe_compound: a CornerNoiseModel needs the camera's intrinsics")
    for det in own:
        if corner_model:
            sp, sr = noise.marker_sigmas(det.camera_T_marker, det.marker_length, det.cos_angle, intrinsics,
                                         det.corner_sigma)
        else:
            sp, sr = noise.sigmas(det.distance, det.cos_angle, det.marker_length)
        sig_p.append(float(sp))
        sig_r.append(float(sr))
        vis.append(max(det.visibility, 1e-6))
    sig_p, sig_r = np.array(sig_p), np.array(sig_r)
    if weighting == "noise":
        wp, wr = 1.0 / sig_p**2, 1.0 / sig_r**2
    else:
        wp = wr = np.array(vis)

    def fused(poses: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        pq = [matrix_to_pose(T) for T in poses]
        return fuse_poses(np.array([a for a, _ in pq]), np.array([b for _, b in pq]), wp, wr)

    p, q = fused(chosen)
    used = [d.marker_id for d in own]
    covariance = None
    if intrinsics is not None and len(own) > 1:
        joint = compound_pnp(compound, own, intrinsics, pose_to_matrix(p, q), noise if corner_model else None)
        if joint is not None:
            p, q = matrix_to_pose(joint.world_T_compound)
            keep = np.isin(used, joint.marker_ids)
            sig_p, sig_r, used = sig_p[keep], sig_r[keep], joint.marker_ids
            if corner_model:     # the joint pose's own covariance under the corner noise
                sig_p, sig_r = np.array([joint.sigma_position]), np.array([joint.sigma_rotation])
                covariance = joint.position_covariance
    alt_p = alt_q = None
    if len(own) == 1 and len(candidates[0]) > 1:
        alt_p, alt_q = matrix_to_pose(candidates[0][1])
    return CompoundObservation(name=compound.name, position=p, quat=q,
                               sigma_position=float(1.0 / np.sqrt(np.sum(1.0 / sig_p**2))),
                               sigma_rotation=float(1.0 / np.sqrt(np.sum(1.0 / sig_r**2))),
                               marker_ids=tuple(used),
                               alternative_position=alt_p, alternative_quat=alt_q, position_covariance=covariance)

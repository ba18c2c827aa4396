"""The IPPE planar flip resolved over time: both pose hypotheses of every frame, the consistent branch chosen.

A square marker seen nearly face-on has two poses that reproject almost equally well (solvePnP's
IPPE returns both; :mod:`.markers` keeps them, ``ambiguity`` ≈ 1). Either branch moves smoothly
over time; a wrong choice shows as a jump of tens of degrees where the true pose barely moved,
and a tracker that picks per frame the hypothesis nearer its prediction follows whichever branch it
started on. Offline, the choice is a shortest path over the frames (Viterbi, two states per
measured frame): a transition costs the squared rotation and position change between the chosen
hypotheses of consecutive measured frames, whitened by a random walk over the time between them
(σ² Δt plus twice the measurement variance); taking the alternative (the solution with the larger
reprojection error) costs ``alternative_cost`` nats. The branch most frames' best solutions agree
on wins, and a run of flipped frames inside it is switched back as a whole.

:func:`orientation_flips` counts what the issue calls a flip: frames whose perceived orientation
jumps more than 10° from the previous frame while the true one moves less than 2°.

In one frame, the neighbours decide (:func:`choose_by_neighbours`): a marker that shares a rigid compound (a
board, a box) with other markers seen in the same image has a third pose, the one its neighbours predict
through the compound's geometry; the hypothesis nearer that prediction for most neighbours is taken. The
marker's pose stays its own (one of its two IPPE solutions); only the branch is chosen. A marker with no
neighbour keeps IPPE's choice, and stills give nothing more to choose by.

A lone marker whose corners do not tell its two solutions apart is *reported*, not guessed
(:func:`ambiguous_markers`): the alternative's corner residuals exceed the best one's by less than
:data:`BRANCH_CHI2` corner variances. In a still nothing else can decide; ``record`` marks the body's pose
``ambiguous`` there and gives the other solution beside it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Iterable

import numpy as np

from ..errors import DataError

__all__ = ["consistent_branch", "orientation_flips", "choose_by_neighbours", "branch_chi2", "ambiguous_markers",
           "FLIP_JUMP_DEG", "FLIP_TRUTH_DEG", "BRANCH_CHI2"]

FLIP_JUMP_DEG = 10.0
"""A perceived orientation change above this (degrees, frame to frame) ..."""
FLIP_TRUTH_DEG = 2.0
"""... while the true one changes less than this counts as a flip."""
BRANCH_CHI2 = 25.0
"""A marker's IPPE branch counts as decided by its corners when the alternative's squared corner residuals exceed
the best one's by at least this many corner variances: the two solutions' corners then lie about 5 σ apart, and
noise picks the wrong one for about 1 % of markers (Φ(−2.5)). Measured on rendered boards under six camera effects
(docs/perception.md, with the σ of :func:`ambiguous_markers`): every marker read alone that was > 10° off had a smaller
χ², 0 of 196–291 per effect above it; 24–51 % of all markers had one."""


def _angles(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Geodesic angles (rad) between rotations given as xyzw quaternions (..., 4)."""
    dot = np.abs(np.sum(qa * qb, axis=-1)) / (np.linalg.norm(qa, axis=-1) * np.linalg.norm(qb, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def consistent_branch(t: np.ndarray, quats: np.ndarray, alternative_quats: np.ndarray,
                      positions: np.ndarray | None = None, alternative_positions: np.ndarray | None = None,
                      sigma_rotation: np.ndarray | float = 0.02, sigma_position: np.ndarray | float = 0.005,
                      angular_rate: float = 0.3, speed: float = 0.1, alternative_cost: float = 1.0) -> np.ndarray:
    """(T,) bool: frames where the alternative hypothesis lies on the most consistent branch.

    ``quats``/``alternative_quats`` (T, 4) xyzw; NaN rows: no measurement / no alternative. Optional
    positions (T, 3) of both hypotheses add their changes to the cost. ``sigma_*``: measurement σ per frame
    (rad, m); ``angular_rate`` (rad/√s) and ``speed`` (m/√s): random-walk σ of the motion between frames.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(quats, dtype=float)
    qa = np.asarray(alternative_quats, dtype=float)
    T = len(t)
    if q.shape != (T, 4) or qa.shape != (T, 4):
        raise DataError(f"consistent_branch: expected quaternions (T, 4) for T = {T}, got {q.shape}, {qa.shape}")
    use_p = positions is not None and alternative_positions is not None
    p = np.asarray(positions, dtype=float) if use_p else np.zeros((T, 3))
    pa = np.asarray(alternative_positions, dtype=float) if use_p else np.zeros((T, 3))
    pa = np.where(np.isfinite(pa), pa, p)
    sr = np.broadcast_to(np.asarray(sigma_rotation, dtype=float), (T,))
    sp = np.broadcast_to(np.asarray(sigma_position, dtype=float), (T,))
    measured = np.flatnonzero(np.all(np.isfinite(q), axis=1))
    choice = np.zeros(T, bool)
    if measured.size == 0:
        return choice
    has_alt = np.all(np.isfinite(qa), axis=1)
    hyp_q = np.stack([q, np.where(has_alt[:, None], qa, q)], axis=1)        # (T, 2, 4)
    hyp_p = np.stack([p, pa], axis=1)                                      # (T, 2, 3)
    unary = np.where(has_alt[:, None], [0.0, alternative_cost], [0.0, np.inf])  # (T, 2)
    cost = unary[measured[0]].copy()
    back = []
    for prev, k in zip(measured[:-1], measured[1:]):
        dt = t[k] - t[prev]
        var_r = angular_rate ** 2 * dt + sr[k] ** 2 + sr[prev] ** 2
        var_p = speed ** 2 * dt + sp[k] ** 2 + sp[prev] ** 2
        ang = _angles(hyp_q[prev][:, None, :], hyp_q[k][None, :, :])        # (2 prev, 2 next)
        step = 0.5 * ang ** 2 / var_r
        if use_p:
            step = step + 0.5 * np.sum((hyp_p[prev][:, None, :] - hyp_p[k][None, :, :]) ** 2, axis=-1) / var_p
        total = cost[:, None] + step
        back.append(np.argmin(total, axis=0))
        cost = total[back[-1], [0, 1]] + unary[k]
    state = int(np.argmin(cost))
    choice[measured[-1]] = state == 1
    for k, pointers in zip(measured[-2::-1], back[::-1]):
        state = int(pointers[state])
        choice[k] = state == 1
    return choice


def orientation_flips(perceived_quats: np.ndarray, true_quats: np.ndarray, jump_deg: float = FLIP_JUMP_DEG,
                      truth_deg: float = FLIP_TRUTH_DEG) -> int:
    """Frames k whose perceived orientation turned > ``jump_deg`` from frame k−1 while the truth turned < ``truth_deg``."""
    a = np.asarray(perceived_quats, dtype=float)
    b = np.asarray(true_quats, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 4:
        raise DataError(f"orientation_flips: expected two (T, 4) quaternion arrays, got {a.shape}, {b.shape}")
    jump = np.degrees(_angles(a[1:], a[:-1]))
    truth = np.degrees(_angles(b[1:], b[:-1]))
    ok = np.isfinite(jump) & np.isfinite(truth)
    return int(np.sum(ok & (jump > jump_deg) & (truth < truth_deg)))



def choose_by_neighbours(detections: list, compounds: Iterable) -> list:
    """``detections`` (:class:`~dbnimit.perception.markers.MarkerDetection`) with each marker's IPPE branch chosen
    by its neighbours: for every other detected marker of a compound it belongs to, the neighbour's pose times the
    compound's geometry predicts this one's; where the alternative solution is nearer that prediction (in
    rotation) for more than half of its neighbours, best and alternative are swapped. Markers without an
    alternative or without neighbours are returned as they are. The neighbours' own IPPE choices vote as detected
    (one flipped neighbour among several is outvoted)."""
    index = {d.marker_id: k for k, d in enumerate(detections)}
    for_alternative = np.zeros(len(detections), int)
    voters = np.zeros(len(detections), int)
    for compound in compounds:
        ids = [i for i in compound.compound_T_markers if i in index]
        if len(ids) < 2:
            continue
        rows = [index[i] for i in ids]
        R_marker = np.array([compound.compound_T_markers[i][:3, :3] for i in ids])           # compound_R_marker
        R_world = np.array([detections[k].world_T_marker[:3, :3] for k in rows])              # world_R_marker
        R_compound = np.einsum("nij,nkj->nik", R_world, R_marker)                             # each neighbour's view
        predicted = np.einsum("nij,mjk->mnik", R_compound, R_marker)                          # [marker, neighbour]
        for m, k in enumerate(rows):
            alternative = detections[k].alternative_world_T_marker
            if alternative is None:
                continue
            others = np.arange(len(ids)) != m
            # cos of the angle grows with trace(Aᵀ P): the nearer hypothesis has the larger trace
            best = np.einsum("ij,nij->n", R_world[m], predicted[m, others])
            alt = np.einsum("ij,nij->n", alternative[:3, :3], predicted[m, others])
            for_alternative[k] += int(np.sum(alt > best))
            voters[k] += int(others.sum())
    return [_swapped(d) if voters[k] and for_alternative[k] > voters[k] / 2 else d for k, d in enumerate(detections)]


def _branch_sums(detection, intrinsics) -> tuple[float, float]:
    """Σ‖corner residual‖² (px²) of the best and of the alternative IPPE solution (the latter inf without one)."""
    import cv2

    from .camera_model import marker_corner_points

    poses = [detection.camera_T_marker]
    if detection.alternative_world_T_marker is not None:
        world_T_camera = detection.world_T_marker @ np.linalg.inv(detection.camera_T_marker)
        poses.append(np.linalg.solve(world_T_camera, detection.alternative_world_T_marker))
    points = marker_corner_points(detection.marker_length)
    sums = []
    for T in poses:
        projected = cv2.projectPoints(points, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], intrinsics.K,
                                      np.asarray(intrinsics.dist, float))[0].reshape(4, 2)
        sums.append(float(np.sum((projected - detection.corners) ** 2)))
    return sums[0], (sums[1] if len(sums) > 1 else float("inf"))


def branch_chi2(detection, intrinsics, corner_px: float) -> float:
    """How much worse the alternative IPPE solution explains the marker's corners than the best one:
    (Σ‖alternative's corner residual‖² − Σ‖best's‖²) / ``corner_px``²; infinite without an alternative."""
    best, alternative = _branch_sums(detection, intrinsics)
    return (alternative - best) / max(corner_px, 1e-6) ** 2


def ambiguous_markers(detections: list, compounds: Iterable, intrinsics, noise=None,
                      threshold: float = BRANCH_CHI2) -> set[int]:
    """Ids of the markers whose IPPE branch nothing in this frame decides: no neighbour of a shared compound in
    view (:func:`choose_by_neighbours` decides those) and :func:`branch_chi2` below ``threshold``. The corner σ is
    the larger of the marker's own (edge fits × ``edge_scale``) and the one-number σ of ``noise`` (a
    :class:`~dbnimit.perception.camera_model.CornerNoiseModel`; its defaults when None or another model), and at
    least the σ the marker's own fit leaves (its best solution's squared corner residuals over their 2 degrees of
    freedom, 8 coordinates less 6 pose parameters): a marker whose corners are worse than the model says (far and
    small, smeared) must not look surer than it is. On the effects renders this took the markers > 10° off and not
    reported from 0–6 to 0 per effect (docs/perception.md)."""
    from .camera_model import CornerNoiseModel

    noise = noise if isinstance(noise, CornerNoiseModel) else CornerNoiseModel()
    seen = {d.marker_id for d in detections}
    with_neighbours = set()
    for compound in compounds:
        ids = [i for i in compound.compound_T_markers if i in seen]
        if len(ids) >= 2:
            with_neighbours.update(ids)
    out = set()
    for d in detections:
        if d.marker_id in with_neighbours or d.alternative_world_T_marker is None:
            continue
        best, alternative = _branch_sums(d, intrinsics)
        sigma = max(noise.corner_px(d.cos_angle, d.corner_sigma), noise.corner_px(d.cos_angle), np.sqrt(best / 2.0))
        if (alternative - best) / max(sigma, 1e-6) ** 2 < threshold:
            out.add(d.marker_id)
    return out


def _swapped(d):
    """The detection with its alternative IPPE solution as the pose (and the former pose as the alternative)."""
    world_T_camera = d.world_T_marker @ np.linalg.inv(d.camera_T_marker)
    camera_T_marker = np.linalg.solve(world_T_camera, d.alternative_world_T_marker)
    t = camera_T_marker[:3, 3]
    distance = float(np.linalg.norm(t))
    error = d.reprojection_error / d.ambiguity if d.ambiguity > 0 else d.reprojection_error
    return replace(d, camera_T_marker=camera_T_marker, world_T_marker=d.alternative_world_T_marker,
                   alternative_world_T_marker=d.world_T_marker, distance=distance,
                   cos_angle=float(camera_T_marker[:3, 2] @ (-t / distance)), reprojection_error=float(error),
                   ambiguity=float(d.ambiguity and 1.0 / d.ambiguity))

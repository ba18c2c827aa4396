"""A moving camera told apart from moving objects: bodies that keep their poses relative to one another are the
static scene, and when they move together in the image it is the camera that moved.

Without this, a hand-held camera makes every body move in the camera's frame: a resting board "moves" and
``record`` infers a grasp from it. Here the static bodies are found (pairs whose relative pose stays within
:data:`RIGID_POSITION` / :data:`RIGID_ANGLE` over the frames both are seen; the largest group of mutually rigid
objects, at least two) or declared (the marker map's ``world: NAME``), and each frame's observations are carried
into one fixed frame by the correction ``C_k`` that holds the static bodies still: with a declared world body
``C_k = inv(world_T_body(k))`` (the world frame is that body's frame), otherwise ``C_k`` puts the static bodies
back where they were in the frame that saw most of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..poses import invert_transform, matrix_to_pose
from .compounds import CompoundObservation

__all__ = ["CameraMotion", "static_bodies", "camera_motion", "apply_correction", "RIGID_POSITION", "RIGID_ANGLE",
           "MOVED_POSITION", "MOVED_ANGLE"]

RIGID_POSITION = 0.02
"""m: two bodies whose distance stays this close to its median (90 % of common frames) are rigid ..."""
RIGID_ANGLE = np.radians(15.0)
"""... with their relative rotation this close (loose: a single face-on marker's rotation is noisy)."""
MOVED_POSITION = 0.03
"""m: static bodies whose camera-frame poses spread this far (or MOVED_ANGLE) mean the camera moved."""
MOVED_ANGLE = np.radians(5.0)
MIN_COMMON = 3
"""Frames two bodies must be seen together in before they are judged rigid."""


@dataclass(frozen=True)
class CameraMotion:
    """Per-frame corrections (T, 4, 4) into the fixed frame, the static bodies used, and whether the camera moved."""

    corrections: np.ndarray
    static: tuple[str, ...]
    moved: bool
    declared: bool
    rest: dict[str, np.ndarray] = field(default_factory=dict)   # static body -> its one pose (4x4) in the fixed frame


def _relative_spread(a: Sequence[CompoundObservation | None], b: Sequence[CompoundObservation | None]):
    """(distance spread m, relative-rotation spread rad), 90th percentiles over the frames both are seen in; the
    distance between the bodies does not change when the camera moves, and it does not suffer from a single
    marker's rotation noise (its flip ambiguity) as a relative pose would."""
    pairs = [(x, y) for x, y in zip(a, b) if x is not None and y is not None]
    if len(pairs) < MIN_COMMON:
        return None
    d = np.array([np.linalg.norm(x.position - y.position) for x, y in pairs])
    rel = Rotation.from_quat([x.quat for x, _ in pairs]).inv() * Rotation.from_quat([y.quat for _, y in pairs])
    dr = (rel.mean().inv() * rel).magnitude()
    return float(np.percentile(np.abs(d - np.median(d)), 90)), float(np.percentile(dr, 90))


def static_bodies(observations: dict[str, Sequence[CompoundObservation | None]], candidates: Sequence[str]) -> list[str]:
    """The largest group (≥ 2) of ``candidates`` that stay rigid with one another over the frames; [] if none."""
    names = [n for n in candidates if n in observations and any(o is not None for o in observations[n])]
    rigid = set()
    for a, b in combinations(names, 2):
        spread = _relative_spread(observations[a], observations[b])
        if spread is not None and spread[0] <= RIGID_POSITION and spread[1] <= RIGID_ANGLE:
            rigid.add((a, b))
            rigid.add((b, a))
    for size in range(len(names), 1, -1):      # a handful of objects: the largest group by brute force
        for group in combinations(names, size):
            if all((a, b) in rigid for a, b in combinations(group, 2)):
                return list(group)
    return []


def _spread(obs: Sequence[CompoundObservation | None]) -> tuple[float, float]:
    seen = [o for o in obs if o is not None]
    if len(seen) < 2:
        return 0.0, 0.0
    p = np.array([o.position for o in seen])
    R = Rotation.from_quat([o.quat for o in seen])
    return (float(np.max(np.linalg.norm(p - np.median(p, axis=0), axis=1))),
            float(np.max((R.mean().inv() * R).magnitude())))


def camera_motion(observations: dict[str, Sequence[CompoundObservation | None]], candidates: Sequence[str],
                  world: str | None = None, t: np.ndarray | None = None) -> CameraMotion | None:
    """The per-frame corrections that hold the static scene still, or None when there is nothing to correct
    (no declared ``world`` body and no two rigid objects, or they did not move in the image).

    With the frames' times ``t`` (a video, not stills) the corrections — the camera's motion — are smoothed by
    the pose tracker: a hand-held camera moves smoothly, while each frame's estimate carries the static markers'
    noise (a single marker's rotation noise, times the lever to every other body)."""
    T = len(next(iter(observations.values())))
    if world is not None:
        static = [world]
    else:
        static = static_bodies(observations, candidates)
        if len(static) < 2:
            return None
    moved = any(d > MOVED_POSITION or a > MOVED_ANGLE for d, a in (_spread(observations[n]) for n in static))
    if world is None and not moved:
        return None
    corrections = np.full((T, 4, 4), np.nan)
    reference = {}
    if world is not None:
        reference = {world: np.eye(4)}
        for k, o in enumerate(observations[world]):
            if o is not None:
                corrections[k] = invert_transform(o.world_T_compound)
    else:
        # reference: each static body's pose in the frame that saw most of them; then, once, the mean of its
        # corrected poses over all frames (one frame's noise is not the reference's)
        counts = [sum(observations[n][k] is not None for n in static) for k in range(T)]
        k0 = int(np.argmax(counts))
        reference = {n: observations[n][k0].world_T_compound for n in static if observations[n][k0] is not None}
        for _ in range(2):
            corrections = _corrections(observations, static, reference, T)
            corrected = {n: [C @ observations[n][k].world_T_compound for k, C in enumerate(corrections)
                             if observations[n][k] is not None and np.isfinite(C[0, 0])] for n in static}
            reference = {n: _mean_pose(v) for n, v in corrected.items() if v}
    known = np.flatnonzero(np.isfinite(corrections[:, 0, 0]))
    if not len(known):
        return None
    if t is not None and len(known) >= 2:
        corrections = _smoothed(np.asarray(t, float), corrections, observations, static)
    for k in range(T):               # frames without a static body: the nearest frame's camera (held)
        if not np.isfinite(corrections[k, 0, 0]):
            corrections[k] = corrections[known[np.argmin(np.abs(known - k))]]
    return CameraMotion(corrections=corrections, static=tuple(static), moved=moved, declared=world is not None,
                        rest=reference)


def _smoothed(t: np.ndarray, corrections: np.ndarray, observations, static) -> np.ndarray:
    """The corrections tracked over time (RTS smoother), each frame's σ from its static bodies' (position σ plus
    rotation σ times the body's distance, as the correction's translation carries it)."""
    from ..poses import pose_to_matrix
    from .tracking import TrackerSettings, track_poses

    T = len(corrections)
    pos, quat = np.full((T, 3), np.nan), np.full((T, 4), np.nan)
    sp, sr = np.ones(T), np.ones(T)
    for k in range(T):
        seen = [observations[n][k] for n in static if observations[n][k] is not None]
        if not seen or not np.isfinite(corrections[k, 0, 0]):
            continue
        pos[k], quat[k] = matrix_to_pose(corrections[k])
        sr[k] = 1.0 / np.sqrt(sum(1.0 / max(o.sigma_rotation, 1e-6) ** 2 for o in seen))
        sp[k] = 1.0 / np.sqrt(sum(1.0 / (o.sigma_position ** 2 + (o.sigma_rotation * np.linalg.norm(o.position)) ** 2
                                         + 1e-12) for o in seen))
    track = track_poses(t, pos, quat, sp, sr, TrackerSettings(resolve_flips=False))
    return np.array([pose_to_matrix(p, q) for p, q in zip(track.position, track.quat)])


def _mean_pose(poses: list[np.ndarray]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = np.mean([P[:3, 3] for P in poses], axis=0)
    T[:3, :3] = Rotation.from_matrix([P[:3, :3] for P in poses]).mean().as_matrix()
    return T


def _points(obs: CompoundObservation, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(4, 3) points standing for a body's pose — its origin and its axes' tips at the lever σ_p / σ_r, where a
    rotation error moves them as much as the position error — and their weights (4,) 1 / σ_p²."""
    lever = float(np.clip(obs.sigma_position / max(obs.sigma_rotation, 1e-6), 0.01, 1.0))
    pts = np.vstack([pose[:3, 3], pose[:3, 3] + lever * pose[:3, :3].T])
    return pts, np.full(4, 1.0 / max(obs.sigma_position, 1e-4) ** 2)


def _corrections(observations, static, reference, T: int) -> np.ndarray:
    """Per frame the rigid C (weighted Kabsch) that carries the static bodies' observed poses onto the reference."""
    corrections = np.full((T, 4, 4), np.nan)
    for k in range(T):
        src, dst, w = [], [], []
        for n in static:
            o = observations[n][k]
            if o is None or n not in reference:
                continue
            a, wa = _points(o, o.world_T_compound)
            b, _ = _points(o, reference[n])
            src.append(a)
            dst.append(b)
            w.append(wa)
        if not src:
            continue
        src, dst, w = np.concatenate(src), np.concatenate(dst), np.concatenate(w)
        w = w / w.sum()
        cs, cd = w @ src, w @ dst
        H = ((src - cs) * w[:, None]).T @ (dst - cd)
        U, _, Vt = np.linalg.svd(H)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        R = Vt.T @ D @ U.T
        C = np.eye(4)
        C[:3, :3], C[:3, 3] = R, cd - R @ cs
        corrections[k] = C
    return corrections


def apply_correction(obs: CompoundObservation | None, C: np.ndarray) -> CompoundObservation | None:
    """``obs`` carried by the correction ``C`` (4x4) into the fixed frame (alternative hypothesis and position
    covariance too)."""
    if obs is None:
        return None
    p, q = matrix_to_pose(C @ obs.world_T_compound)
    alt_p = alt_q = None
    if obs.alternative_quat is not None:
        from ..poses import pose_to_matrix

        alt_p, alt_q = matrix_to_pose(C @ pose_to_matrix(obs.alternative_position, obs.alternative_quat))
    cov = None if obs.position_covariance is None else C[:3, :3] @ obs.position_covariance @ C[:3, :3].T
    return replace(obs, position=p, quat=q, alternative_position=alt_p, alternative_quat=alt_q,
                   position_covariance=cov)

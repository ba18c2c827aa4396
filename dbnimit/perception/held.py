"""Fill the frames where a held object's markers are hidden from the pose of the hand that holds it.

While a hand carries an object, the hand and its fingers often hide the object's markers for
seconds (pouring: the bottle is unseen for 8 s of its 10 s carry, measured); a constant-velocity
tracker then drifts 20-30 cm off. A rigid grasp keeps the object's pose in the hand's frame
constant, so over such a gap the object's pose is the hand's tracked pose composed with the
hand-object pose measured just before and just after the gap (interpolated in time). A gap is
filled only when those two measurements agree (the object was held all along); an object left
lying while the hand moves on changes its hand-relative pose and keeps its tracker estimate.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .compounds import CompoundObservation
from .tracking import TrackedPoses

__all__ = ["fill_held_gaps", "HeldGapSettings"]


class HeldGapSettings:
    """When a gap counts as held, and how much a filled frame is trusted."""

    def __init__(self, min_gap: int = 2, flank: int = 3, max_position_change: float = 0.03,
                 max_rotation_change: float = np.radians(15.0), max_holder_distance: float = 0.3,
                 sigma_position: float = 0.01, sigma_rotation: float = np.radians(5.0)) -> None:
        self.min_gap = int(min_gap)                      # shorter gaps are left to the tracker
        self.flank = int(flank)                          # observations on each side giving the held pose
        self.max_position_change = float(max_position_change)  # m, hand-relative, before vs after
        self.max_rotation_change = float(max_rotation_change)  # rad
        self.max_holder_distance = float(max_holder_distance)  # m: farther from the hand is not held
        self.sigma_position = float(sigma_position)      # m, of a filled observation
        self.sigma_rotation = float(sigma_rotation)      # rad


def _relative(holder: TrackedPoses, k: int, obs: CompoundObservation) -> tuple[np.ndarray, Rotation]:
    """The observation's pose in the holder's frame at frame ``k``."""
    R_h = Rotation.from_quat(holder.quat[k])
    return R_h.inv().apply(obs.position - holder.position[k]), R_h.inv() * Rotation.from_quat(obs.quat)


AGREE = 0.01
"""m: flank observations whose hand-relative positions are this close support the same grasp."""


def _best_pair(holder: TrackedPoses, observations: Sequence[CompoundObservation | None], before: list[int],
               after: list[int]) -> tuple[int, int, float, float]:
    """The (before, after) pair of observations giving the hand-relative grasp: (k0, k1, position change m,
    rotation change rad). Markers half hidden by the closing hand give single estimates several cm off, and two
    of them can agree with each other (the same half of the marker hidden): the pair chosen is the one most of
    the flank observations support (hand-relative position within :data:`AGREE` of both), then the one
    agreeing best (position change + 0.1 m/rad × rotation change), the nearest the gap among equals."""
    relative = {k: _relative(holder, k, observations[k]) for k in before + after}
    best, best_key = None, None
    for k0 in before:
        p0, r0 = relative[k0]
        for k1 in after:
            p1, r1 = relative[k1]
            dp, dr = float(np.linalg.norm(p1 - p0)), float((r0.inv() * r1).magnitude())
            support = sum(max(np.linalg.norm(p - p0), np.linalg.norm(p - p1)) <= AGREE for p, _ in relative.values())
            key = (-support, dp + 0.1 * dr)
            if best_key is None or key < best_key:
                best, best_key = (k0, k1, dp, dr), key
    return best


def _observed_near(observations, start: int, step: int, count: int) -> list[int]:
    out, k = [], start
    while 0 <= k < len(observations) and len(out) < count:
        if observations[k] is not None:
            out.append(k)
        k += step
    return out


def fill_held_gaps(t: np.ndarray, observations: Sequence[CompoundObservation | None], holder: TrackedPoses,
                   settings: HeldGapSettings | None = None) -> list[CompoundObservation | None]:
    """``observations`` with every held gap (see the module docstring) filled by the holder's pose times
    the hand-relative pose interpolated across the gap; filled frames have no marker ids. The fill spans
    from the best-agreeing observation before the gap to the one after it (:func:`_best_pair`), so the
    outliers of a half-hidden object between them are replaced too."""
    s = settings or HeldGapSettings()
    t = np.asarray(t, float)
    out = list(observations)
    missing = np.array([o is None for o in observations] + [False])
    k = 0
    while k < len(observations):
        if not missing[k]:
            k += 1
            continue
        end = k
        while missing[end + 1]:
            end += 1
        before = _observed_near(observations, k - 1, -1, s.flank)
        after = _observed_near(observations, end + 1, 1, s.flank)
        if end - k + 1 >= s.min_gap and before and after:
            k0, k1, dp, dr = _best_pair(holder, observations, before, after)
            (p0, r0), (p1, r1) = _relative(holder, k0, observations[k0]), _relative(holder, k1, observations[k1])
            close = max(np.linalg.norm(p0), np.linalg.norm(p1)) <= s.max_holder_distance
            if close and dp <= s.max_position_change and dr <= s.max_rotation_change:
                ta, tb = t[k0], t[k1]
                slerp = Slerp([ta, tb], Rotation.concatenate([r0, r1]))
                name = observations[k0].name
                for j in range(k0 + 1, k1):
                    w = (t[j] - ta) / (tb - ta) if tb > ta else 0.0
                    R_h = Rotation.from_quat(holder.quat[j])
                    position = holder.position[j] + R_h.apply((1.0 - w) * p0 + w * p1)
                    quat = (R_h * slerp([t[j]])[0]).as_quat()
                    out[j] = CompoundObservation(name=name, position=position, quat=quat,
                                                 sigma_position=s.sigma_position, sigma_rotation=s.sigma_rotation,
                                                 marker_ids=())
        k = end + 1
    return out

"""Whether frames form a motion or are independent photos (``record``'s ``motion="auto"``).

A filmed motion is smooth at its frame rate: between three consecutive frames a body's change of velocity is
smaller than its displacement (the second difference of its poses is smaller than the first). Independent
photos of a scene — the camera somewhere else for each — move every body at random: for independent
positions the second difference is *larger* than the first in most triples. Only triples where the body
moved clearly (more than :data:`SIGNIFICANT` σ of its measurement, or :data:`MIN_STEP` / :data:`MIN_TURN`)
count; a resting body says nothing either way.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .compounds import CompoundObservation

__all__ = ["rough_fraction", "look_like_stills", "STILLS_FRACTION", "SIGNIFICANT", "MIN_STEP", "MIN_TURN"]

SIGNIFICANT = 5.0
"""A step counts when it exceeds this many measurement σ ..."""
MIN_STEP = 0.01
"""... and this much (m) ..."""
MIN_TURN = np.radians(3.0)
"""... or turns by this much."""
STILLS_FRACTION = 0.5
"""Frames are stills when more than this fraction of the clear-moving triples are rough."""


def rough_fraction(observations: Sequence[CompoundObservation | None]) -> tuple[int, int]:
    """(rough, counted): consecutive triples of seen frames where the body moved clearly, and how many of those
    had a second difference larger than their larger first difference (position or rotation)."""
    seen = [o for o in observations if o is not None]
    rough = counted = 0
    for a, b, c in zip(seen, seen[1:], seen[2:]):
        d1, d2 = b.position - a.position, c.position - b.position
        Ra, Rb, Rc = (Rotation.from_quat(o.quat) for o in (a, b, c))
        w1, w2 = (Rb * Ra.inv()).as_rotvec(), (Rc * Rb.inv()).as_rotvec()
        step = max(np.linalg.norm(d1), np.linalg.norm(d2))
        turn = max(np.linalg.norm(w1), np.linalg.norm(w2))
        sigma_p = max(a.sigma_position, b.sigma_position, c.sigma_position)
        sigma_r = max(a.sigma_rotation, b.sigma_rotation, c.sigma_rotation)
        moved_p = step > max(SIGNIFICANT * sigma_p, MIN_STEP)
        moved_r = turn > max(SIGNIFICANT * sigma_r, MIN_TURN)
        if not (moved_p or moved_r):
            continue
        counted += 1
        if (moved_p and np.linalg.norm(d2 - d1) > step) or (moved_r and np.linalg.norm(w2 - w1) > turn):
            rough += 1
    return rough, counted


def look_like_stills(observations: dict[str, Sequence[CompoundObservation | None]]) -> bool:
    """True when, over all bodies, more than :data:`STILLS_FRACTION` of the clearly moving triples are rough."""
    rough = counted = 0
    for obs in observations.values():
        r, c = rough_fraction(obs)
        rough, counted = rough + r, counted + c
    return counted > 0 and rough > STILLS_FRACTION * counted

"""Hand paths in task space: via points over task progress, interpolated smoothly (thesis ch. 6 tasks).

A path is given over task progress s ∈ [0, 1] (the time warp of :mod:`.timewarp` maps clock time
to progress). Positions pass through their via points by a shape-preserving piecewise-cubic
(PCHIP) interpolant per coordinate: it never overshoots, so a run of via points at one height is
travelled at exactly that height (the constant transport height of thesis fig 6.2) and the hand
comes to rest where a coordinate turns. Directions of the constrained hand axis move between
their key directions along great circles with a smooth-step (minimum-jerk) profile per segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.spatial import geometric_slerp

from ..errors import ConfigError

__all__ = ["HandPath", "smoothstep"]


def smoothstep(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile 10τ³ − 15τ⁴ + 6τ⁵ on [0, 1] (zero velocity and acceleration at both ends)."""
    tau = np.clip(np.asarray(tau, float), 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


@dataclass(frozen=True)
class HandPath:
    """Via points: progress ``s`` (K,) from 0 to 1, hand positions (K, 3) and world directions (K, 3)
    of the hand axis a task constrains (palm, bottle axis, sponge normal)."""

    s: np.ndarray
    positions: np.ndarray
    directions: np.ndarray

    def __post_init__(self) -> None:
        s = np.asarray(self.s, float)
        p = np.asarray(self.positions, float)
        d = np.asarray(self.directions, float)
        if s.ndim != 1 or s.size < 2 or s[0] != 0.0 or s[-1] != 1.0 or np.any(np.diff(s) <= 0):
            raise ConfigError(f"hand path s: expected increasing progress values from 0 to 1, got {s.tolist()}")
        if p.shape != (s.size, 3) or d.shape != (s.size, 3):
            raise ConfigError(f"hand path: expected ({s.size}, 3) positions and directions, got {p.shape}, {d.shape}")
        norms = np.linalg.norm(d, axis=1)
        if np.any(norms < 1e-9):
            raise ConfigError("hand path directions: expected non-zero vectors")
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "directions", d / norms[:, None])

    def position(self, s: np.ndarray) -> np.ndarray:
        """Hand positions (N, 3) at progress values s (N,)."""
        return PchipInterpolator(self.s, self.positions, axis=0)(np.clip(s, 0.0, 1.0))

    def direction(self, s: np.ndarray) -> np.ndarray:
        """Unit directions (N, 3) of the constrained hand axis at progress values s (N,)."""
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, 1.0)
        seg = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.s.size - 2)
        out = np.empty((s.size, 3))
        for k in np.unique(seg):
            mask = seg == k
            a, b = self.directions[k], self.directions[k + 1]
            tau = smoothstep((s[mask] - self.s[k]) / (self.s[k + 1] - self.s[k]))
            out[mask] = a if np.allclose(a, b) else geometric_slerp(a, b, tau)
        return out

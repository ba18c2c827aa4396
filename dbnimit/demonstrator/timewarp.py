"""Human-like timing: a smooth, monotone, non-linear warp of a demonstration's progress over time.

Two demonstrations by a person never share their timing: one lingers over the grasp, another
hurries the transport. The warp w maps normalised clock time u ∈ [0, 1] to task progress
s = w(u) with w(0) = 0, w(1) = 1 and w' > 0 (so the path is traversed once, forwards):
w(u) = u + Σ_k a_k sin(kπu)/(kπ), whose derivative 1 + Σ_k a_k cos(kπu) stays positive when
Σ|a_k| < 1. This is exactly what the time warping of thesis §4.2 is there to undo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["TimeWarp", "random_time_warp"]


@dataclass(frozen=True)
class TimeWarp:
    """s = u + Σ_k a_k sin(kπu)/(kπ) on [0, 1]; ``coefficients`` are a_1..a_K with Σ|a_k| < 1."""

    coefficients: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if float(np.sum(np.abs(self.coefficients))) >= 1.0:
            raise ConfigError(f"time warp coefficients {list(self.coefficients)}: expected sum of |a_k| < 1 "
                              "(otherwise the warp is not monotone)")

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """Task progress s (same shape as u) at normalised clock time u ∈ [0, 1]."""
        u = np.asarray(u, float)
        s = u.copy()
        for k, a in enumerate(self.coefficients, start=1):
            s = s + a * np.sin(k * np.pi * u) / (k * np.pi)
        return np.clip(s, 0.0, 1.0)

    def rate(self, u: np.ndarray) -> np.ndarray:
        """ds/du (> 0 everywhere)."""
        u = np.asarray(u, float)
        out = np.ones_like(u)
        for k, a in enumerate(self.coefficients, start=1):
            out = out + a * np.cos(k * np.pi * u)
        return out


def random_time_warp(rng: np.random.Generator, strength: float = 0.45, terms: int = 3) -> TimeWarp:
    """A random warp whose coefficients sum in absolute value to ``strength`` (< 1): the larger, the
    more the pace changes within a demonstration (0.45 lets the pace vary by about ±45 %)."""
    if not 0.0 <= strength < 1.0 or terms < 1:
        raise ConfigError(f"time warp: expected 0 <= strength < 1 and terms >= 1, got {strength}, {terms}")
    raw = rng.normal(size=terms) / np.arange(1, terms + 1)
    total = np.sum(np.abs(raw))
    coefficients = raw * (strength / total) if total > 0 else np.zeros(terms)
    return TimeWarp(tuple(float(a) for a in coefficients))

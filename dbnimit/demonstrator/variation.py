"""A script's draws for one demonstration (``sample_context``): uniform in a range and Gaussian jitter, from the
demonstration's generator, or their nominal values — the range's middle, no jitter — without one."""

from __future__ import annotations

import numpy as np

__all__ = ["Variation"]


class Variation:
    """Draws of one demonstration from ``rng``; ``rng=None``: the nominal scene (no variation)."""

    def __init__(self, rng: np.random.Generator | None) -> None:
        self.rng = rng

    def uniform(self, lo: float, hi: float) -> float:
        """A draw in [lo, hi]; the middle without a generator."""
        return 0.5 * (lo + hi) if self.rng is None else float(self.rng.uniform(lo, hi))

    def jitter(self, scale: float, size: int = 3) -> list[float]:
        """``size`` Gaussian offsets of standard deviation ``scale``; zeros without a generator."""
        return [0.0] * size if self.rng is None else (scale * self.rng.standard_normal(size)).tolist()

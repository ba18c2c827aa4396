"""Mix a learned path with a simple baseline by as much as an inner leave-one-out says (issue 23 item 4).

A learned trajectory model can lose to the plain mean of the demonstrations blended to the new start and
end on a data set whose demonstrations vary little beyond those two points (handwriting). Rather than
pick one of the two for every data set, each skill gets its own mix ``w · model + (1 − w) · baseline``:
``w`` from a grid (by default 1 = the model or 0 = the baseline, :data:`MIX_GRID`) is the one whose paths,
in an inner leave-one-out over that skill's training demonstrations only, come closest to the held-out
ones (RMSE over normalised time): the baseline where the model does not pay, the model where it does.
The held-out demonstration of an outer fold is never looked at.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import DataError

__all__ = ["MIX_GRID", "resampled", "mixed_path", "path_rmse", "choose_mix"]

MIX_GRID = (1.0, 0.0)
"""Candidate weights of the model (ties: the first, the model itself): the model or the baseline, picked per skill.
A finer grid (0.75, 0.5, 0.25 too) chose 0.75 in one reach_target fold from its 8 training demos and doubled that
fold's RMSE (3.2 -> 6.6; docs/benchmarks.md)."""


def resampled(x: np.ndarray, n: int = 100) -> np.ndarray:
    """A path (T, d) resampled linearly to ``n`` points by normalised time."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or len(x) < 2:
        raise DataError(f"baseline_mix: expected a path of shape (T >= 2, d), got {x.shape}")
    s, q = np.linspace(0.0, 1.0, len(x)), np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(q, s, x[:, k]) for k in range(x.shape[1])], axis=1)


def mixed_path(model: np.ndarray, baseline: np.ndarray, weight: float, n: int = 100) -> np.ndarray:
    """``weight · model + (1 − weight) · baseline``, both resampled to ``n`` points by normalised time."""
    if not 0.0 <= weight <= 1.0:
        raise DataError(f"baseline_mix: weight: expected a fraction in [0, 1], got {weight!r}")
    return weight * resampled(model, n) + (1.0 - weight) * resampled(baseline, n)


def path_rmse(a: np.ndarray, b: np.ndarray, n: int = 100) -> float:
    """sqrt(mean_t ‖a(t) − b(t)‖²) after resampling both paths to ``n`` points."""
    return float(np.sqrt(np.mean(np.sum((resampled(a, n) - resampled(b, n)) ** 2, axis=1))))


def choose_mix(models: Sequence[np.ndarray], baselines: Sequence[np.ndarray], held: Sequence[np.ndarray],
                     grid: Sequence[float] = MIX_GRID, n: int = 100) -> tuple[float, dict[float, float]]:
    """The weight of ``grid`` whose mixes of the inner folds' ``models`` and ``baselines`` paths have the lowest mean
    RMSE to the ``held``-out demonstrations' paths (one of each per inner fold); and every weight's score."""
    if not (len(models) == len(baselines) == len(held)) or not models:
        raise DataError(f"baseline_mix: expected one model path, baseline path and held-out path per inner fold, got "
                        f"{len(models)}, {len(baselines)}, {len(held)}")
    scores = {float(w): float(np.mean([path_rmse(mixed_path(m, b, w, n), h, n)
                                       for m, b, h in zip(models, baselines, held)])) for w in grid}
    return min(scores, key=scores.get), scores

"""Temporal alignment of demonstrations (thesis §4.2): DTW and DDTW with slope weighting (d),
multiple alignment in a binary tree, and a plot of one pairwise alignment.

    aligned = dbnimit.align.align_demonstrations(demos, method="ddtw", signals=("effector", "mug"))
"""

from __future__ import annotations

from .dtw import (
    DTWResult,
    accumulated_cost,
    accumulated_cost_loop,
    band_limits,
    cost_matrix,
    ddtw,
    ddtw_derivative,
    ddtw_features,
    dtw,
    warping_path,
    wrapped_l1_cost,
)
from .multiple import MultipleAlignment, align_demonstrations, multiple_alignment, signal_series

__all__ = [
    "DTWResult",
    "MultipleAlignment",
    "accumulated_cost",
    "accumulated_cost_loop",
    "align_demonstrations",
    "band_limits",
    "cost_matrix",
    "ddtw",
    "ddtw_derivative",
    "ddtw_features",
    "dtw",
    "multiple_alignment",
    "signal_series",
    "warping_path",
    "wrapped_l1_cost",
]

"""Checks for the typed parameters of factor types (their ``Params`` dataclasses, docs/new_factor.md)."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

__all__ = ["number", "numbers"]


def number(factor: str, key: str, value, unit: str, allow_zero: bool = False, at_most: float | None = None,
           at_least: float | None = None) -> float:
    """A finite number > 0 (≥ 0 with ``allow_zero``; within [``at_least``, ``at_most``] when given), else a
    ConfigError naming ``reproduction.factor_params.<factor>.<key>``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    ok = (np.isfinite(v) and (v >= 0 if allow_zero else v > 0) and (at_most is None or v <= at_most)
          and (at_least is None or v >= at_least))
    if not ok:
        bound = (f" and >= {at_least}" if at_least is not None else "") + (f" and <= {at_most}" if at_most is not None else "")
        raise ConfigError(f"reproduction.factor_params.{factor}.{key}: expected a {'non-negative' if allow_zero else 'positive'} "
                          f"number ({unit}){bound}, got {value!r}")
    return v


def numbers(factor: str, key: str, value, count: int, unit: str) -> tuple[float, ...]:
    """``count`` positive finite numbers, else a ConfigError naming the parameter."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (count,) or not np.all(np.isfinite(arr) & (arr > 0)):
        raise ConfigError(f"reproduction.factor_params.{factor}.{key}: expected {count} positive number(s) ({unit}), "
                          f"got {value!r}")
    return tuple(float(x) for x in arr)

"""Joint limits for IK: clamp limited joints after every step, wrap continuous ones, and the rest pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["JointLimits"]


@dataclass(frozen=True)
class JointLimits:
    """Position limits (n,) of a chain; a revolute joint with both limits infinite is continuous."""

    lower: np.ndarray
    upper: np.ndarray
    continuous: np.ndarray

    @classmethod
    def of_chain(cls, chain) -> "JointLimits":
        """Read ``chain.lower``, ``chain.upper`` and ``chain.joint_types`` (see docs/contracts.md)."""
        lower = np.asarray(chain.lower, dtype=float).reshape(-1)
        upper = np.asarray(chain.upper, dtype=float).reshape(-1)
        if lower.shape != (chain.n,) or upper.shape != (chain.n,) or np.any(lower > upper):
            raise ConfigError(f"{getattr(chain, 'name', 'chain')}: joint limits must be (n,) arrays with lower <= upper")
        revolute = np.array([t != "prismatic" for t in chain.joint_types], dtype=bool)
        continuous = revolute & np.isneginf(lower) & np.isposinf(upper)
        return cls(lower, upper, continuous)

    def apply(self, q: np.ndarray) -> np.ndarray:
        """Clamp ``q`` (B, n) into the limits and wrap continuous joints to [−π, π)."""
        q = np.clip(q, self.lower, self.upper)
        if np.any(self.continuous):
            q[:, self.continuous] = (q[:, self.continuous] + np.pi) % (2.0 * np.pi) - np.pi
        return q

    def rest_pose(self, rest: tuple[float, ...] | None) -> np.ndarray:
        """The null-space goal: ``rest`` if given (checked), else the middle of the limits, 0 where unlimited."""
        n = len(self.lower)
        if rest is not None:
            q_rest = np.asarray(rest, dtype=float)
            if q_rest.shape != (n,):
                raise ConfigError(f"IKSettings: rest_pose has {q_rest.size} values; expected {n} (one per joint)")
            return q_rest
        finite = np.isfinite(self.lower) & np.isfinite(self.upper)
        return np.where(finite, 0.5 * (np.where(finite, self.lower, 0.0) + np.where(finite, self.upper, 0.0)), 0.0)

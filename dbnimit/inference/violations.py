"""What the judge reports: a violation of a row (or a request) and a conflict between relations.

Their own module so that the judge and the request rows (:mod:`.requests`) share them without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Violation", "Conflict"]


@dataclass(frozen=True)
class Violation:
    """The plan is ``sigmas`` σ (> ``success_sigmas``) from the fused target of the tight task rows at ``slice``,
    along principal axis ``row`` (0 … D−1 position, D … rotation); ``constraint`` is the relation contributing
    most along that axis, ``cause`` one of "obstacle" (excused: the obstacle forces it, :mod:`.forced`), "beyond
    what the obstacle needs", "joint limit", "reach", "trade-off", "request" (a judged factor's row, :mod:`.requests`);
    ``amount`` the deviation in m (position axes) or rad (rotation axes, judged rows: in their own units)."""

    constraint: str
    slice: int
    row: int
    sigmas: float
    cause: str = "trade-off"
    amount: float = 0.0

    def __str__(self) -> str:
        unit = f"{self.amount * 100:.1f} cm" if self.cause != "request" and self.row < 3 else f"{self.amount:.3g}"
        if self.cause != "request" and self.row >= 3:
            unit = f"{np.degrees(self.amount):.1f} deg"
        return f"{self.constraint}, slice {self.slice}, {self.sigmas:.1f}σ ({unit}), {self.cause}"


@dataclass(frozen=True)
class Conflict:
    """Relations that no effector pose satisfies together at ``slices`` (first, last): at their best compromise
    some row of each is still ``sigmas`` σ off (> ``success_sigmas``)."""

    constraints: tuple[str, ...]
    slices: tuple[int, int]
    sigmas: float

    def __str__(self) -> str:
        return f"{' / '.join(self.constraints)}, slices {self.slices[0]}–{self.slices[1]}, {self.sigmas:.1f}σ"

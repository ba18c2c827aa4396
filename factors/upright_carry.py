"""Carry a grasped object without tilting it: between consecutive slices of the carry the tool turns about
the vertical only.

The learned relations hold the tool's orientation to the object's initial pose no tighter than the task's
angle floor (15° for pick-and-place, tasks/pick_and_place.yaml), so around an obstacle the optimum may tilt
the tool while it holds the box and put it down 15-17° askew: released with a corner 13 mm above the table,
it fell and came to rest 2 cm from the target (U-shape variant, docs/benchmarks.md "Tasks"). An object that
stood on the table and is held rigidly keeps its up axis where the tool's up axis u_t = R_tᵀ e_z was at the
grasp; these rows ask u_{t+1} − u_t ~ N(0, σ² I) for every pair (t, t+1) the gripper holds across, which
keeps the object as upright as it was picked up and leaves the turn about the vertical free.

The carry comes from the skill's grasp regression (thesis §5.2: the grasp is one more learned signal):
``problem.grasp`` (L,) probability that the gripper is closed (the skill's learned grasp), closed where ≥ 0.5;
σ (rad per slice) is :class:`Params` ``sigma`` (default 0.01). Without a grasp signal the factor adds nothing.
Jacobian: dR = [ω]× R gives du = Rᵀ (e_z × ω) = Rᵀ [e_z]× J_ω dq.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..grasping import closed_slices
from ._params import number
from ._terms import PairContext, PairTerm

NAME = "upright_carry"
DESCRIPTION = "held object kept as upright as it was grasped: tool up axis u_{t+1} - u_t ~ N(0, sigma^2) while closed"
JUDGED = False  # the box's uprightness at the release is judged by the predicted outcome (a tipped box)

DEFAULT_SIGMA = 0.01
"""Rad per slice: the tilt a pair of carry slices may add at one standard deviation."""


@dataclass(frozen=True)
class Params:
    """``sigma``: rad per slice the tool's view of the vertical may change while carrying."""

    sigma: float = DEFAULT_SIGMA

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", number(NAME, "sigma", self.sigma, "rad", at_least=1e-6))

_EZ_CROSS = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])   # v -> e_z × v


def carry_pairs(grasp: np.ndarray | None, L: int) -> np.ndarray:
    """(L−1,) bool: the pairs (t, t+1) with the gripper closed at both slices (grasp probability ≥ 0.5)."""
    if grasp is None:
        return np.zeros(max(L - 1, 0), bool)
    grasp = np.asarray(grasp, dtype=float).reshape(-1)
    if grasp.shape != (L,):
        raise ConfigError(f"problem.grasp: expected one grasp probability per slice ({L}), got {grasp.shape}")
    closed = closed_slices(grasp)
    return closed[:-1] & closed[1:]


def up_axis_rows(R: np.ndarray, Jw: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """The world vertical in the tool frame u = Rᵀ e_z (K, 3) and du/dq (K, 3, n) = Rᵀ [e_z]× J_ω."""
    Rt = np.swapaxes(R, 1, 2)
    u = Rt[:, :, 2]
    if Jw is None:
        return u, None
    return u, Rt @ (_EZ_CROSS @ Jw)


def build(problem) -> list:
    """Three rows per pair of slices (zero outside the carry), or nothing without a grasp signal or a robot."""
    if problem.L < 2 or getattr(problem.kin, "point", False) or problem.grasp is None:
        return []
    active = carry_pairs(problem.grasp, problem.L)
    if not active.any():
        return []
    sigma = problem.settings.params(NAME).sigma

    def evaluate(pctx: PairContext):
        on = active[np.asarray(pctx.idx)][:, None]                                      # (K, 1)
        a, b = pctx.at(0.0), pctx.at(1.0)
        want = pctx.jacobians
        ua, Ja = up_axis_rows(a.kin.R, a.kin.Jw if want else None)
        ub, Jb = up_axis_rows(b.kin.R, b.kin.Jw if want else None)
        r = np.where(on, (ub - ua) / sigma, 0.0)
        if not want:
            return r, None, None
        mask = on[:, :, None]
        return r, np.where(mask, -Ja / sigma, 0.0), np.where(mask, Jb / sigma, 0.0)

    return [PairTerm(NAME, 3, evaluate, {NAME: slice(0, 3)}, fractions=(0.0, 1.0))]

"""The object about to be grasped is an obstacle to the robot before the grasp: the obstacle hinge of
:mod:`dbnimit.factors.obstacle` against that object, with the hand's spheres let near it only in a short
window before the grasp slice.

The scene's obstacles do not include the objects the task relates the tool to, so nothing keeps the arm
from sweeping through the bottle on its way to the grasp (pouring context 9: the first slice 1.7 cm inside
the bottle, the finger pushed it 17-34 mm; docs/benchmarks.md "Tasks"). These rows add the object, as a box
or a sphere at its pose in the problem's relations, to the obstacle hinge max(0, ε − d)/σ_obs (ε, σ_obs the
problem's obstacle margin and σ) for every slice before the grasp onset g (first slice with
``problem.grasp`` ≥ 0.5, the skill's learned grasp) and the interpolated configurations between them. In the
approach window (the last ``window`` of normalised time before g) only the spheres not carried by the last
joint (the arm, not the hand) keep their rows; from g on the factor adds zero rows.

Typed :class:`Params` (a task file's ``reproduction.factor_params.grasp_approach``, docs/new_factor.md):
``object`` (default: the object whose relation is tightest in position at g), ``half_extents`` (box, object
frame) or ``radius`` (sphere), default the simulated scenes' size of the object
(:mod:`dbnimit.execution.contexts`), ``window`` (default 0.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..grasping import closed_slices
from ._params import number, numbers
from ..geometry import ObstacleArrays
from ..inference.obstacles import ObstacleData
from ._terms import PairContext, PairTerm, SliceContext, SliceTerm
from .interpolated_obstacle import fractions, interpolated_hinge_rows
from .obstacle import hand_spheres, hinge_rows  # noqa: F401 (hand_spheres: also this factor's)

NAME = "grasp_approach"
DESCRIPTION = "the object about to be grasped as an obstacle before the grasp (hand spheres free just before it)"
JUDGED = False  # a hinge on the object: the grasp is judged by the predicted outcome

DEFAULT_WINDOW = 0.1
"""Normalised time before the grasp onset in which the hand's spheres may come near the object."""


@dataclass(frozen=True)
class Params:
    """``object`` (the grasped object; default the relation tightest in position at the grasp), its size as a
    sphere ``radius`` or box ``half_extents`` (m; default the simulated scenes' props), ``window`` (the fraction of
    the task before the grasp in which the hand's spheres may come near it)."""

    object: str | None = None
    radius: float | None = None
    half_extents: tuple[float, ...] | None = None
    window: float = DEFAULT_WINDOW

    def __post_init__(self) -> None:
        if self.object is not None and not isinstance(self.object, str):
            raise ConfigError(f"reproduction.factor_params.{NAME}.object: expected an object name, got {self.object!r}")
        if self.radius is not None:
            object.__setattr__(self, "radius", number(NAME, "radius", self.radius, "m"))
        if self.half_extents is not None:
            count = len(np.asarray(self.half_extents, dtype=object).reshape(-1))
            object.__setattr__(self, "half_extents", numbers(NAME, "half_extents", self.half_extents, count, "m"))
        object.__setattr__(self, "window", number(NAME, "window", self.window, "fraction of the task",
                                                  allow_zero=True, at_most=1.0))


def grasp_onset(grasp, L: int) -> int | None:
    """The first slice with the gripper closed (grasp probability ≥ 0.5), or None without a grasp."""
    if grasp is None:
        return None
    grasp = np.asarray(grasp, dtype=float).reshape(-1)
    if grasp.shape != (L,):
        raise ConfigError(f"problem.grasp: expected one grasp probability per slice ({L}), got {grasp.shape}")
    closed = np.flatnonzero(closed_slices(grasp))
    return int(closed[0]) if len(closed) else None


def sphere_masks(L: int, onset: int, window_slices: int, hand: np.ndarray) -> np.ndarray:
    """(L, S) bool: which sphere rows act at each slice — all before the window, the non-hand spheres in the
    ``window_slices`` slices before ``onset``, none from ``onset`` on."""
    mask = np.zeros((L, len(hand)), bool)
    start = max(onset - window_slices, 0)
    mask[:start] = True
    mask[start:onset] = ~hand
    return mask


def _object_name(problem, onset: int) -> str:
    """The object named in the parameters, else the one whose relation is tightest in position at the onset."""
    names = [rel.object for rel in problem.relations]
    name = problem.settings.params(NAME).object
    if name is not None:
        if name not in names:
            raise ConfigError(f"reproduction.factor_params.{NAME}.object = {name!r}: expected one of the "
                              f"relations' objects {sorted(set(names))}")
        return str(name)
    D = problem.kin.dim
    spread = [float(np.sum(rel.var[onset, :D])) for rel in problem.relations]
    return names[int(np.argmin(spread))]


def approach_obstacle(problem, onset: int) -> ObstacleData:
    """The grasped object as an obstacle at its pose at the onset slice, sized by the parameters (``half_extents``
    box or ``radius`` sphere) or the simulated scenes' props."""
    params = problem.settings.params(NAME)
    name = _object_name(problem, onset)
    rel = next(r for r in problem.relations if r.object == name)
    center, R = np.asarray(rel.obj_p[onset], dtype=float), np.asarray(rel.obj_R[onset], dtype=float)
    label = f"grasp_approach:{name}"
    if params.radius is not None:
        return ObstacleData("sphere", center, radius=float(params.radius), label=label)
    half = params.half_extents
    if half is None:
        from ..execution.contexts import BOTTLE_HALF, OBJECT_HALF

        half = {"bottle": BOTTLE_HALF, "object": OBJECT_HALF}.get(name)
        if half is None:
            raise ConfigError(f"reproduction.factor_params.{NAME}.half_extents: no size known for object {name!r}; "
                              f"expected {problem.kin.dim} half extents (m) or a radius")
    half = np.asarray(half, dtype=float).reshape(-1)
    if half.shape != (problem.kin.dim,):
        raise ConfigError(f"reproduction.factor_params.{NAME}.half_extents: expected {problem.kin.dim} numbers, "
                          f"got {half.tolist()}")
    return ObstacleData("box", center, half_extents=half, R=R, label=label)


def build(problem) -> list:
    """A slice term and a pair term of S hinge rows (zero where masked), or nothing without a grasp or a robot."""
    if getattr(problem.kin, "point", False) or not problem.relations:
        return []
    onset = grasp_onset(problem.grasp, problem.L)
    if not onset:
        return []
    window = problem.settings.params(NAME).window
    obstacle = approach_obstacle(problem, onset)
    mask = sphere_masks(problem.L, onset, int(round(window * (problem.L - 1))), hand_spheres(problem.kin))
    if getattr(problem, "sphere_active", None) is not None:
        mask &= problem.sphere_active   # the gripper's state, the carried object (:mod:`dbnimit.inference.carried`)
    arrays = ObstacleArrays([obstacle])
    eps, sigma = problem.settings.obstacle_margin, problem.settings.obstacle_sigma
    radii = problem.kin.sphere_radii
    S = len(radii)

    def evaluate_slices(ctx: SliceContext):   # only the acting spheres' pairs are evaluated
        return hinge_rows(ctx, arrays, radii, eps, sigma, active=mask[np.asarray(ctx.idx)])

    terms = [SliceTerm(NAME, S, evaluate_slices, {obstacle.label: slice(0, S)}, needs_spheres=True)]
    m = int(problem.settings.obstacle_interpolation)
    if m == 0 or problem.L < 2:
        return terms
    taus = fractions(m)

    def evaluate_pairs(pctx: PairContext):   # a pair acts as its later slice does
        return interpolated_hinge_rows(pctx, arrays, radii, eps, sigma, taus, S, mask[np.asarray(pctx.idx) + 1])

    terms.append(PairTerm(f"{NAME}_between", m * S, evaluate_pairs, {f"{obstacle.label}:between": slice(0, m * S)},
                          fractions=tuple(float(x) for x in taus)))
    return terms

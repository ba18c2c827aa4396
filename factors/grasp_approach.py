"""The object about to be grasped is an obstacle to the robot before the grasp: the obstacle hinge of
:mod:`dbnimit.factors.obstacle` against that object, with the hand's spheres let near it only in a short
window before the grasp slice.

The scene's obstacles do not include the objects the task relates the tool to, so nothing keeps the arm
from sweeping through the bottle on its way to the grasp (pouring context 9: the first slice 1.7 cm inside
the bottle, the finger pushed it 17-34 mm; docs/benchmarks.md "Tasks"). These rows add the object, as a box
or a sphere at its pose in the problem's relations, to the obstacle hinge max(0, ε − d)/σ_obs (ε, σ_obs the
problem's obstacle margin and σ) for every slice before the grasp onset g (first slice with
``settings.extra["grasp"]`` ≥ 0.5) and the interpolated configurations between them. In the approach window
(the last ``grasp_approach_window`` of normalised time before g) only the spheres not carried by the last
joint (the arm, not the hand) keep their rows; from g on the factor adds zero rows.

``settings.extra`` keys (docs/new_factor.md): ``grasp`` (set by ``reproduce``), ``grasp_approach_object``
(default: the object whose relation is tightest in position at g), ``grasp_approach_half_extents`` (box,
object frame) or ``grasp_approach_radius`` (sphere), default the simulated scenes' size of the object
(:mod:`dbnimit.execution.contexts`), ``grasp_approach_window`` (default 0.1).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..geometry import ObstacleArrays
from ..inference.problem import ObstacleData
from ._terms import PairContext, PairTerm, SliceContext, SliceTerm, SparseRows
from .interpolated_obstacle import fractions, interpolated_hinge_rows
from .obstacle import hinge_rows

NAME = "grasp_approach"
DESCRIPTION = "the object about to be grasped as an obstacle before the grasp (hand spheres free just before it)"

DEFAULT_WINDOW = 0.1
"""Normalised time before the grasp onset in which the hand's spheres may come near the object."""


def grasp_onset(grasp, L: int) -> int | None:
    """The first slice with the gripper closed (grasp probability ≥ 0.5), or None without a grasp."""
    if grasp is None:
        return None
    grasp = np.asarray(grasp, dtype=float).reshape(-1)
    if grasp.shape != (L,):
        raise ConfigError(f"settings.extra['grasp']: expected one grasp probability per slice ({L}), got {grasp.shape}")
    closed = np.flatnonzero(grasp >= 0.5)
    return int(closed[0]) if len(closed) else None


def hand_spheres(kin) -> np.ndarray:
    """(S,) bool: the collision spheres moved by every joint (the last link: palm and fingers)."""
    counts = getattr(getattr(kin, "chain", None), "sphere_joint_counts", None)
    if counts is None:
        return np.ones(len(kin.sphere_radii), bool)
    return np.asarray(counts) >= kin.n


def sphere_masks(L: int, onset: int, window_slices: int, hand: np.ndarray) -> np.ndarray:
    """(L, S) bool: which sphere rows act at each slice — all before the window, the non-hand spheres in the
    ``window_slices`` slices before ``onset``, none from ``onset`` on."""
    mask = np.zeros((L, len(hand)), bool)
    start = max(onset - window_slices, 0)
    mask[:start] = True
    mask[start:onset] = ~hand
    return mask


def _object_name(problem, onset: int) -> str:
    """The object named in settings.extra, else the one whose relation is tightest in position at the onset."""
    extra = problem.settings.extra
    names = [rel.object for rel in problem.relations]
    name = extra.get("grasp_approach_object")
    if name is not None:
        if name not in names:
            raise ConfigError(f"settings.extra['grasp_approach_object'] = {name!r}: expected one of the "
                              f"relations' objects {sorted(set(names))}")
        return str(name)
    D = problem.kin.dim
    spread = [float(np.sum(rel.var[onset, :D])) for rel in problem.relations]
    return names[int(np.argmin(spread))]


def approach_obstacle(problem, onset: int) -> ObstacleData:
    """The grasped object as an obstacle at its pose at the onset slice, sized from settings.extra
    (``grasp_approach_half_extents`` box or ``grasp_approach_radius`` sphere) or the simulated scenes' props."""
    extra = problem.settings.extra
    name = _object_name(problem, onset)
    rel = next(r for r in problem.relations if r.object == name)
    center, R = np.asarray(rel.obj_p[onset], dtype=float), np.asarray(rel.obj_R[onset], dtype=float)
    label = f"grasp_approach:{name}"
    if extra.get("grasp_approach_radius") is not None:
        radius = _positive(extra["grasp_approach_radius"], "grasp_approach_radius", 1)[0]
        return ObstacleData("sphere", center, radius=float(radius), label=label)
    half = extra.get("grasp_approach_half_extents")
    if half is None:
        from ..execution.contexts import BOTTLE_HALF, OBJECT_HALF

        half = {"bottle": BOTTLE_HALF, "object": OBJECT_HALF}.get(name)
        if half is None:
            raise ConfigError(f"settings.extra['grasp_approach_half_extents']: no size known for object {name!r}; "
                              f"expected {problem.kin.dim} half extents (m) or settings.extra['grasp_approach_radius']")
    return ObstacleData("box", center, half_extents=_positive(half, "grasp_approach_half_extents", problem.kin.dim),
                        R=R, label=label)


def _positive(value, key: str, count: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (count,) or not np.all(np.isfinite(arr) & (arr > 0)):
        raise ConfigError(f"settings.extra[{key!r}] = {value!r}: expected {count} positive number(s) in metres")
    return arr


def _masked(r: np.ndarray, J, on: np.ndarray):
    """Rows and Jacobian with the rows outside ``on`` (K, rows) zeroed (dense or SparseRows)."""
    r = np.where(on, r, 0.0)
    if J is None:
        return r, None
    if isinstance(J, SparseRows):
        keep = on[J.slots, J.rows]
        return r, SparseRows(J.slots[keep], J.rows[keep], J.values[keep], J.shape)
    return r, np.where(on[..., None], J, 0.0)


def build(problem) -> list:
    """A slice term and a pair term of S hinge rows (zero where masked), or nothing without a grasp or a robot."""
    extra = problem.settings.extra
    if getattr(problem.kin, "point", False) or not problem.relations:
        return []
    onset = grasp_onset(extra.get("grasp"), problem.L)
    if not onset:
        return []
    window = float(extra.get("grasp_approach_window", DEFAULT_WINDOW))
    if not (np.isfinite(window) and 0.0 <= window <= 1.0):
        raise ConfigError(f"settings.extra['grasp_approach_window'] = {window}: expected a fraction of the task in [0, 1]")
    obstacle = approach_obstacle(problem, onset)
    mask = sphere_masks(problem.L, onset, int(round(window * (problem.L - 1))), hand_spheres(problem.kin))
    arrays = ObstacleArrays([obstacle])
    eps, sigma = problem.settings.obstacle_margin, problem.settings.obstacle_sigma
    radii = problem.kin.sphere_radii
    S = len(radii)

    def evaluate_slices(ctx: SliceContext):
        r, J = hinge_rows(ctx, arrays, radii, eps, sigma)
        return _masked(r, J, mask[np.asarray(ctx.idx)])

    terms = [SliceTerm(NAME, S, evaluate_slices, {obstacle.label: slice(0, S)}, needs_spheres=True)]
    m = int(problem.settings.obstacle_interpolation)
    if m == 0 or problem.L < 2:
        return terms
    taus = fractions(m)

    def evaluate_pairs(pctx: PairContext):
        on = np.tile(mask[np.asarray(pctx.idx) + 1], (1, len(taus)))  # a pair acts as its later slice does
        r, Ja, Jb = interpolated_hinge_rows(pctx, arrays, radii, eps, sigma, taus, S)
        _, Jb = _masked(r, Jb, on)
        return (*_masked(r, Ja, on), Jb)

    terms.append(PairTerm(f"{NAME}_between", m * S, evaluate_pairs, {f"{obstacle.label}:between": slice(0, m * S)},
                          fractions=tuple(float(x) for x in taus)))
    return terms

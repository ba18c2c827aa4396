"""Global seeds from a sampling planner: OMPL's RRT-Connect in joint space around the colliding parts of a seed.

The thesis ends on the global planning step (§7.2): "rapidly-exploring random trees or probabilistic roadmaps ...
may perform in real time". Here the straight seed (the IK of the fused task targets, :func:`.seeds.fused_seed`) is
kept wherever it is clear; every run of slices where it collides (at the slices or along the motion between them,
checked at the planner's resolution) is cut out with a pad on each side, and RRT-Connect connects the clear
configurations at the window's two ends in joint space, checked against the inference's own collision model (the
robot's spheres and the problem's obstacles, :func:`dbnimit.factors.obstacle.clearance`). OMPL's path simplifier
shortcuts the path, and it is laid on the window's slices at constant joint-space speed. Motions are checked every
``sampling_resolution`` rad (0.01: at 0.05 rad sampled paths clipped obstacles by millimetres), all configurations of
one motion in one batched FK call. Why OMPL: docs/sampling.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..factors.obstacle import clearance

# ``Problem`` (dbnimit.inference.problem) is named in annotations only: importing it, or the judge, would put this
# module into the package's one known import cycle (tests/test_imports.py)

__all__ = ["SampledPath", "CollisionModel", "plan_motion", "colliding_windows", "sampled_seed"]


class CollisionModel:
    """Clearance of configurations in ``problem``'s collision model: valid where every acting robot sphere keeps at
    least ``required`` m from every obstacle (default: the hard clearance δ the optimiser enforces). ``active`` (S,)
    the spheres that act (default: all; :meth:`over` the slices of a window: those acting at any of them — the
    carried object's, the gripper's open or closed ones)."""

    def __init__(self, problem: "Problem", required: float | None = None, resolution: float | None = None,
                 active: np.ndarray | None = None) -> None:
        self.problem = problem
        self.required = float(problem.settings.hard_clearance if required is None else required)
        self.resolution = float(problem.settings.sampling_resolution if resolution is None else resolution)
        self.active = None if active is None else np.asarray(active, dtype=bool)
        self.states = 0  # configurations checked

    def over(self, a: int, b: int) -> "CollisionModel":
        """The same model with the spheres that act anywhere in slices [a, b] (between them included)."""
        acting = self.problem.active_spheres(np.arange(a, b + 1)) if hasattr(self.problem, "active_spheres") else None
        return CollisionModel(self.problem, self.required, self.resolution,
                              None if acting is None else np.any(acting, axis=0))

    def clearances(self, Q: np.ndarray) -> np.ndarray:
        """Least sphere-to-obstacle clearance (K,) of each configuration (K, n); +inf without obstacles."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        self.states += len(Q)
        if not self.problem.obstacles:
            return np.full(len(Q), np.inf)
        d = clearance(self.problem, self.problem.kin.centers(Q))
        if self.active is not None:
            d = np.where(self.active[None, :, None], d, np.inf)
        return d.min(axis=(1, 2))

    def along(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clearance at every slice of the trajectory ``Q`` (L, n) (L,) and the least along each interval (L−1,), its
        straight joint-space motion checked every ``resolution``, endpoints included; the spheres acting at each slice
        and between slices (the problem's masks, :func:`dbnimit.factors.obstacle.clearance`)."""
        Q = np.asarray(Q, dtype=float)
        L, problem = len(Q), self.problem
        if not problem.obstacles:
            return np.full(L, np.inf), np.full(max(L - 1, 0), np.inf)
        at = clearance(problem, problem.kin.centers(Q), idx=np.arange(L)).min(axis=(1, 2))
        if L < 2:
            return at, np.zeros(0)
        steps = np.maximum(1, np.ceil(np.max(np.abs(np.diff(Q, axis=0)), axis=1) / self.resolution)).astype(int)
        owner = np.repeat(np.arange(L - 1), steps - 1)
        tau = (np.arange(len(owner)) - np.repeat(np.cumsum(steps - 1) - (steps - 1), steps - 1) + 1) / steps[owner]
        between = np.minimum(at[:-1], at[1:])
        if len(owner):
            X = (1.0 - tau[:, None]) * Q[owner] + tau[:, None] * Q[owner + 1]
            np.minimum.at(between, owner, clearance(problem, problem.kin.centers(X), idx=owner,
                                                    between=True).min(axis=(1, 2)))
        self.states += L + len(owner)
        return at, between

    def valid(self, Q: np.ndarray) -> np.ndarray:
        """Per configuration: clear of every obstacle by ``required`` (K,) bool."""
        return self.clearances(Q) >= self.required

    def motion_valid(self, a: np.ndarray, b: np.ndarray) -> bool:
        """The straight joint-space motion a → b is valid at every ``resolution`` step (no joint moves more between
        two checked configurations); endpoints included."""
        steps = max(1, int(np.ceil(np.max(np.abs(b - a)) / self.resolution)))
        tau = np.linspace(0.0, 1.0, steps + 1)[:, None]
        return bool(np.all(self.valid((1.0 - tau) * a + tau * b)))


@dataclass(frozen=True)
class SampledPath:
    """A collision-free joint-space path ``waypoints`` (K, n) from RRT-Connect and the simplifier (None when none was
    found within the time budget), ``seconds`` of planning and simplifying, ``states`` configurations checked."""

    waypoints: np.ndarray | None
    seconds: float
    states: int

    @property
    def found(self) -> bool:
        return self.waypoints is not None


def _bounds(problem: "Problem", a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The joint range of the search: the robot's limits; an unlimited joint (or a point) ± π (± 0.5 m for a point's
    coordinates) around its two ends."""
    kin = problem.kin
    reach = 0.5 if kin.point else np.pi
    lo = np.where(np.isfinite(kin.lower), kin.lower, np.minimum(a, b) - reach)
    hi = np.where(np.isfinite(kin.upper), kin.upper, np.maximum(a, b) + reach)
    return np.minimum(lo, np.minimum(a, b)), np.maximum(hi, np.maximum(a, b))


def plan_motion(problem: "Problem", a: np.ndarray, b: np.ndarray, seconds: float | None = None,
                seed: int | None = None, model: CollisionModel | None = None) -> SampledPath:
    """RRT-Connect from configuration ``a`` to ``b`` (both must be valid) in ``problem``'s collision model, then OMPL's
    path simplifier (shortcuts, vertex reduction); motions checked at the model's resolution."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    s = problem.settings
    model = model or CollisionModel(problem)
    budget = float(s.sampling_seconds if seconds is None else seconds)
    started, before = time.perf_counter(), model.states
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if not (model.valid(a)[0] and model.valid(b)[0]):
        return SampledPath(None, time.perf_counter() - started, model.states - before)
    n = len(a)
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(s.sampling_seed if seed is None else seed) + 1)  # OMPL: seed 0 means "random"
    space = ob.RealVectorStateSpace(n)
    lo, hi = _bounds(problem, a, b)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    info = setup.getSpaceInformation()

    def as_array(state) -> np.ndarray:
        return np.fromiter((state[i] for i in range(n)), dtype=float, count=n)

    class Motions(ob.MotionValidator):
        def checkMotion(self, s1, s2, *_):  # noqa: N802 (OMPL's name)
            return model.motion_valid(as_array(s1), as_array(s2))

    setup.setStateValidityChecker(lambda state: bool(model.valid(as_array(state))[0]))
    motions = Motions(info)
    info.setMotionValidator(motions)
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i], goal[i] = float(a[i]), float(b[i])
    setup.setStartAndGoalStates(start, goal)
    setup.setPlanner(og.RRTConnect(info))
    solved = setup.solve(budget)
    if not setup.haveExactSolutionPath():
        return SampledPath(None, time.perf_counter() - started, model.states - before)
    del solved
    setup.simplifySolution(max(0.0, min(0.5 * budget, budget - (time.perf_counter() - started))))
    path = setup.getSolutionPath()
    waypoints = np.array([as_array(path.getState(i)) for i in range(path.getStateCount())])
    waypoints[0], waypoints[-1] = a, b
    return SampledPath(waypoints, time.perf_counter() - started, model.states - before)


def retime(waypoints: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Configurations along the polyline ``waypoints`` (K, n) at the given fractions (M,) of its joint-space arc
    length (0 and 1: the ends)."""
    step = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    if s[-1] <= 0.0:
        return np.repeat(waypoints[:1], len(fractions), axis=0)
    at = np.asarray(fractions, dtype=float) * s[-1]
    return np.stack([np.interp(at, s, waypoints[:, j]) for j in range(waypoints.shape[1])], axis=1)


def colliding_windows(problem: "Problem", Q: np.ndarray, model: CollisionModel | None = None,
                      first: int = 0, pad: int | None = None) -> list[tuple[int, int]]:
    """Windows [a, b] of slices (a < b, from ``first`` on) that cover every collision of ``Q`` (L, n) — slices and the
    motion between them (:meth:`CollisionModel.along`) below the model's clearance — padded by ``pad`` slices
    (default: a run's length, at least 3) on each side and widened until both ends are valid; overlapping windows are
    merged. A run whose padded window has no valid end is left out (nothing to connect to)."""
    model = model or CollisionModel(problem)
    Q = np.asarray(Q, dtype=float)
    L = len(Q)
    if not problem.obstacles or L < 2:
        return []
    at, between = model.along(Q)
    bad = at < model.required
    bad[:-1] |= between < model.required
    bad[1:] |= between < model.required
    bad[:first] = False
    if not bad.any():
        return []
    ok = at >= model.required
    runs: list[tuple[int, int]] = []
    flagged = np.flatnonzero(bad)
    splits = np.flatnonzero(np.diff(flagged) > 1)
    for lo, hi in zip(np.r_[flagged[0], flagged[splits + 1]], np.r_[flagged[splits], flagged[-1]]):
        extra = max(3, int(hi - lo) + 1) if pad is None else int(pad)
        a, b = max(int(lo) - extra, first), min(int(hi) + extra, L - 1)
        while a > first and bad[a]:
            a -= 1
        while b < L - 1 and bad[b]:
            b += 1
        if not (ok[a] and ok[b]) or a == b:
            continue
        if runs and a <= runs[-1][1]:
            runs[-1] = (runs[-1][0], b)
        else:
            runs.append((a, b))
    return runs


def sampled_seed(problem: "Problem", Q: np.ndarray, seed: int | None = None, first: int = 0,
                 seconds: float | None = None) -> tuple[np.ndarray, list[SampledPath]] | None:
    """``Q`` (L, n) with every colliding window (:func:`colliding_windows` from slice ``first`` on, closer than the
    obstacle margin ε so that the seed starts outside the hinge; closer than δ where no window's ends keep ε)
    replaced by a sampled, shortcut path between the window's ends, laid on its slices at constant joint-space speed;
    the planner's paths with it (each query within ``seconds``, default ``sampling_seconds``). None when ``Q`` is
    clear or no window could be connected."""
    for required in (problem.settings.obstacle_margin, problem.settings.hard_clearance):
        model = CollisionModel(problem, required=required)
        windows = colliding_windows(problem, Q, model, first=first)
        if windows:
            break
    if not windows:
        return None
    out, paths = np.array(Q, dtype=float), []
    for k, (a, b) in enumerate(windows):
        path = plan_motion(problem, out[a], out[b], seconds, seed=None if seed is None else seed + k,
                           model=model.over(a, b))
        paths.append(path)
        if path.found:
            # constant joint-space speed: the fused seed's own timing crossed a switch of targets in one interval,
            # whose chord then cut the sampled path's corner through the obstacle
            out[a:b + 1] = retime(path.waypoints, np.linspace(0.0, 1.0, b - a + 1))
    if not any(p.found for p in paths):
        return None
    return out, paths

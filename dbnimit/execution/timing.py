"""Per-interval time scaling of a plan's joint path: each interval as slow as the limits need, no slower.

Stretching the whole path by one factor (:func:`dbnimit.sim.retime_path`, ``Plan.time_scale``) lets
its single most demanding interval — a wrist turn inside one slice, the corner the spline rounds —
set the pace of every other one: pouring plans ran 7–10× slower than demonstrated. Here every
interval between the waypoints of the plan's linear path gets its own duration: no shorter than
the demonstrated pace (the floor), longer only where the clamped cubic spline through the
waypoints would exceed a joint's velocity or acceleration limit, found by stretching just the
offending intervals until none does (a final uniform stretch guarantees the limits if the
iteration stops early). Given the robot's dynamics (``stretch``, :func:`dbnimit.sim.dynamics.torque_stretch`),
an interval is also stretched where its motors would need more torque than they have: the URDF's
acceleration limits alone let a Panda detour ask 87 N·m of its shoulder, which then lagged 0.13 rad.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.interpolate import CubicSpline

from ..errors import ConfigError

__all__ = ["split_path", "interval_durations", "retime_intervals", "MAX_WAYPOINT_STEP"]

#: Largest joint step (rad) between the waypoints the controller's spline passes through: the spline rounds the
#: corner at each plan slice within about one waypoint of it (Panda detour at 0.8 of its velocity limits: 5.1 mm
#: off the checked path at 0.1 rad, 3.6 mm at 0.05 rad, 2.0 mm at 0.025 rad, which took 4 % longer than 0.05).
MAX_WAYPOINT_STEP = 0.05
#: Largest ratio of two neighbouring intervals' durations (a spline through very unequal knots rings).
NEIGHBOUR_RATIO = 1.5
#: Fraction of each limit the retimed motion may use (room for the controller's tracking).
LIMIT_FRACTION = 0.98


def split_path(q: np.ndarray, max_step: float = MAX_WAYPOINT_STEP, max_split: int = 32) -> tuple[np.ndarray, int]:
    """The piecewise-linear path through the rows of ``q`` (T, n) cut into k equal parts per interval, k the
    smallest count with no joint step above ``max_step`` rad (at most ``max_split``); returns (waypoints, k):
    row i of ``q`` is waypoint i·k."""
    q = np.asarray(q, dtype=float)
    largest = float(np.max(np.abs(np.diff(q, axis=0)))) if len(q) > 1 else 0.0
    k = int(min(max_split, max(1, np.ceil(largest / max_step))))
    if k == 1:
        return q, 1
    tau = (np.arange(k) / k)[None, :, None]
    inner = ((1.0 - tau) * q[:-1, None, :] + tau * q[1:, None, :]).reshape(-1, q.shape[1])
    return np.vstack([inner, q[-1:]]), k


def _limit_neighbours(h: np.ndarray, ratio: float = NEIGHBOUR_RATIO) -> np.ndarray:
    """Raise durations so that no interval is shorter than 1/``ratio`` of a neighbour (forward and back)."""
    h = h.copy()
    for m in range(1, len(h)):
        h[m] = max(h[m], h[m - 1] / ratio)
    for m in range(len(h) - 2, -1, -1):
        h[m] = max(h[m], h[m + 1] / ratio)
    return h


Stretch = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""(positions, velocities, accelerations) (K, n) each -> (K,) the factor each sample's timing must grow by."""


def _overshoot(spline: CubicSpline, knots: np.ndarray, vmax: np.ndarray, amax: np.ndarray,
               samples: int = 6, stretch: Stretch | None = None) -> np.ndarray:
    """Per interval (M,): the factor its duration must grow by for the spline to respect both limits
    (velocity ratio, square root of the acceleration ratio; acceleration is linear within an interval) and,
    given ``stretch``, the motors' torques (checked at the knots, where the acceleration is largest)."""
    frac = np.linspace(0.0, 1.0, samples)
    dense = knots[:-1, None] + np.diff(knots)[:, None] * frac[None, :]               # (M, samples)
    vel = np.abs(spline(dense.reshape(-1), 1)).reshape(len(knots) - 1, samples, -1)
    v_ratio = np.max(vel / vmax, axis=(1, 2))
    acc = np.max(np.abs(spline(knots, 2)) / amax, axis=1)                             # (M + 1,)
    a_ratio = np.maximum(acc[:-1], acc[1:])
    factor = np.maximum(v_ratio, np.sqrt(a_ratio))
    if stretch is not None:
        torque = stretch(spline(knots), spline(knots, 1), spline(knots, 2))
        factor = np.maximum(factor, np.maximum(torque[:-1], torque[1:]))
    return factor


def interval_durations(waypoints: np.ndarray, floor: float, velocity_limits: np.ndarray,
                       acceleration_limits: np.ndarray, iterations: int = 60,
                       stretch: Stretch | None = None) -> tuple[np.ndarray, float]:
    """Durations (M,) of the M intervals between ``waypoints`` (M + 1, n) and a final uniform factor s ≥ 1:
    the clamped spline through the waypoints at knots cumsum(s·durations) respects both limits.

    Each duration starts at max(``floor``, the slowest joint's step / its velocity limit); the intervals the
    spline still drives past a limit are stretched by their overshoot factor, neighbours kept within
    NEIGHBOUR_RATIO of each other, until none overshoots (at most ``iterations`` rounds; s covers what is left).
    ``stretch`` (optional) adds the factor the robot's torques ask for.
    """
    W = np.asarray(waypoints, dtype=float)
    vmax = LIMIT_FRACTION * np.asarray(velocity_limits, dtype=float)
    amax = LIMIT_FRACTION * np.asarray(acceleration_limits, dtype=float)
    if W.ndim != 2 or W.shape[0] < 2:
        raise ConfigError(f"waypoints: expected a (T, n) array with T >= 2, got shape {W.shape}")
    if not (np.isfinite(floor) and floor > 0):
        raise ConfigError(f"floor: expected a positive duration (s), got {floor}")
    h = np.maximum(floor, np.max(np.abs(np.diff(W, axis=0)) / vmax, axis=1))
    h = _limit_neighbours(h)
    for _ in range(iterations):
        knots = np.r_[0.0, np.cumsum(h)]
        factor = _overshoot(CubicSpline(knots, W, bc_type="clamped", axis=0), knots, vmax, amax, stretch=stretch)
        if np.all(factor <= 1.0):
            return h, 1.0
        h = _limit_neighbours(np.where(factor > 1.0, h * factor * 1.02, h))
    knots = np.r_[0.0, np.cumsum(h)]
    factor = _overshoot(CubicSpline(knots, W, bc_type="clamped", axis=0), knots, vmax, amax, stretch=stretch)
    return h, float(max(1.0, factor.max()) * 1.01)


def retime_intervals(q: np.ndarray, floor: float, velocity_limits: np.ndarray, acceleration_limits: np.ndarray,
                     dt: float, max_step: float = MAX_WAYPOINT_STEP, stretch: Stretch | None = None):
    """Rest-to-rest motion along the linear path through the rows of ``q`` (T, n), sampled every ``dt``, each
    interval timed by :func:`interval_durations` (``floor`` = the slowest a row interval may not be faster than,
    split among its waypoint parts; ``stretch`` the robot's torques, :func:`dbnimit.sim.dynamics.torque_stretch`).
    Returns (``dbnimit.sim.JointProfile``, (T,) time each row is passed)."""
    from ..sim.profiles import JointProfile

    W, k = split_path(q, max_step)
    h, s = interval_durations(W, floor / k, velocity_limits, acceleration_limits, stretch=stretch)
    knots = np.r_[0.0, np.cumsum(h)] * s
    spline = CubicSpline(knots, W, bc_type="clamped", axis=0)
    steps = max(1, int(np.ceil(knots[-1] / dt - 1e-9)))
    t = np.arange(steps + 1) * dt
    tau = np.minimum(t, knots[-1])
    positions, velocities = spline(tau), spline(tau, 1)
    positions[-1], velocities[-1] = W[-1], 0.0
    return JointProfile(t=t, q=positions, qd=velocities), knots[::k]

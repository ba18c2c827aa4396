"""Joint-space motion profiles that respect per-joint velocity and acceleration limits.

Pure numpy, no simulator: :class:`dbnimit.sim.World` samples these profiles at its physics time
step and sends every sample to PyBullet's position controller, so the *commanded* motion is
exactly what is computed here (and what the tests check against the limits).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from ..errors import ConfigError

__all__ = ["JointProfile", "trapezoidal_profile", "retime_path"]


@dataclass(frozen=True)
class JointProfile:
    """A sampled joint motion: times ``t`` (K,) from 0, positions ``q`` (K, n), velocities ``qd`` (K, n)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray

    @property
    def duration(self) -> float:
        """Length of the motion in seconds."""
        return float(self.t[-1])


def _check_limits(name: str, values: np.ndarray, n: int) -> np.ndarray:
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.shape != (n,) or not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise ConfigError(f"{name}: expected {n} finite positive values, got {values.tolist()}")
    return values


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0:
        raise ConfigError(f"dt: expected a positive time step in seconds, got {dt}")
    return dt


def _trapezoid_min_time(distance: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """Shortest time to travel ``distance`` from rest to rest under ``vmax``/``amax`` (per joint)."""
    triangular = distance <= vmax**2 / amax
    return np.where(triangular, 2.0 * np.sqrt(distance / amax), distance / vmax + vmax / amax)


def trapezoidal_profile(
    q_start: np.ndarray,
    q_goal: np.ndarray,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray,
    dt: float,
    duration: float | None = None,
) -> JointProfile:
    """Synchronised rest-to-rest trapezoidal profile from ``q_start`` to ``q_goal``, sampled every ``dt``.

    Every joint starts and stops together: the duration is the slowest joint's time-optimal time
    (or ``duration`` if longer), and each joint gets the trapezoid of that duration with its own
    acceleration limit and the cruise speed ``v = (aT - sqrt(a²T² - 4ad)) / 2`` that covers its
    distance ``d``, so ``|qd| <= velocity_limits`` and ``|qdd| <= acceleration_limits`` throughout.
    """
    q_start = np.asarray(q_start, dtype=float).reshape(-1)
    q_goal = np.asarray(q_goal, dtype=float).reshape(-1)
    n = q_start.size
    if q_goal.shape != (n,):
        raise ConfigError(f"q_goal: expected {n} joint values, got shape {q_goal.shape}")
    vmax = _check_limits("velocity_limits", velocity_limits, n)
    amax = _check_limits("acceleration_limits", acceleration_limits, n)
    dt = _check_dt(dt)
    delta = q_goal - q_start
    distance = np.abs(delta)
    T = float(np.max(_trapezoid_min_time(distance, vmax, amax), initial=0.0))
    if duration is not None:
        if not np.isfinite(duration) or duration < 0:
            raise ConfigError(f"duration: expected a non-negative number of seconds, got {duration}")
        T = max(T, float(duration))
    # Round up to whole steps so the last sample lands on the goal; a longer T only lowers speeds.
    steps = max(1, int(np.ceil(T / dt - 1e-9)))
    T = steps * dt
    t = np.arange(steps + 1) * dt
    # Cruise speed per joint for duration T; the discriminant is >= 0 since T >= the joint's min time.
    disc = np.maximum((amax * T) ** 2 - 4.0 * amax * distance, 0.0)
    v = np.minimum(0.5 * (amax * T - np.sqrt(disc)), vmax)
    ramp = np.divide(v, amax)  # time spent accelerating (= decelerating)
    tt = t[:, None]
    s = np.where(
        tt < ramp,
        0.5 * amax * tt**2,
        np.where(tt <= T - ramp, v * tt - 0.5 * v * ramp, distance - 0.5 * amax * (T - tt) ** 2),
    )
    sd = np.where(tt < ramp, amax * tt, np.where(tt <= T - ramp, v, amax * (T - tt)))
    direction = np.sign(delta)
    q = q_start + direction * s
    q[-1] = q_goal
    qd = direction * np.clip(sd, 0.0, None)
    qd[-1] = 0.0
    return JointProfile(t=t, q=q, qd=qd)


def retime_path(
    waypoints: np.ndarray,
    dt_waypoints: float,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray,
    dt: float,
) -> JointProfile:
    """Smooth rest-to-rest motion through ``waypoints`` (T, n) given every ``dt_waypoints``, sampled every ``dt``.

    The waypoints are joined by a clamped cubic spline (zero velocity at both ends); if its
    velocity or acceleration exceeds a limit, time is stretched uniformly by the smallest factor
    ``s`` that brings both under the limits (velocities scale by 1/s, accelerations by 1/s²).
    """
    waypoints = np.asarray(waypoints, dtype=float)
    if waypoints.ndim != 2 or waypoints.shape[0] < 2:
        raise ConfigError(f"q_traj: expected a (T, n) array with T >= 2, got shape {waypoints.shape}")
    n = waypoints.shape[1]
    vmax = _check_limits("velocity_limits", velocity_limits, n)
    amax = _check_limits("acceleration_limits", acceleration_limits, n)
    dt = _check_dt(dt)
    dt_waypoints = _check_dt(dt_waypoints)
    knots = np.arange(waypoints.shape[0]) * dt_waypoints
    spline = CubicSpline(knots, waypoints, bc_type="clamped", axis=0)
    # Acceleration is piecewise linear (extremes at knots); velocity is piecewise quadratic, so
    # sample it densely and keep a 1 % safety margin on the stretch factor.
    dense = np.linspace(0.0, knots[-1], 20 * (waypoints.shape[0] - 1) + 1)
    peak_v = np.max(np.abs(spline(dense, 1)), axis=0)
    peak_a = np.max(np.abs(spline(knots, 2)), axis=0)
    stretch = max(1.0, float(np.max(peak_v / vmax)), float(np.sqrt(np.max(peak_a / amax))))
    stretch *= 1.01 if stretch > 1.0 else 1.0
    duration = knots[-1] * stretch
    steps = max(1, int(np.ceil(duration / dt - 1e-9)))
    t = np.arange(steps + 1) * dt
    tau = np.minimum(t / stretch, knots[-1])
    q = spline(tau)
    qd = spline(tau, 1) / stretch
    q[-1] = waypoints[-1]
    qd[-1] = 0.0
    return JointProfile(t=t, q=q, qd=qd)

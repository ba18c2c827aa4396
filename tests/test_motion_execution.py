"""The executor follows the checked motion: the tracking measure against the straight joint path, the tool staying on
that path for a plan within the limits and across a jump, and the torque-aware timing keeping a weak arm on it."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit.execution import default_context, execute
from dbnimit.execution.contexts import zora_home_q
from dbnimit.execution.execute import _progress, _tracking
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.inference.testing import ToyArm
from dbnimit.reproduction import Plan


def _plan(q: np.ndarray, dt: float = 0.1) -> Plan:
    L = len(q)
    return Plan(method="test", t=np.arange(L) * dt, q=q, effector=np.zeros((L, 3)), effector_orientation=None,
                residuals={}, nll=0.0, nll_terms={}, seconds=0.0, success={}, min_clearance=np.inf)


def test_progress_projects_the_commanded_sample_onto_its_interval():
    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    rows = np.array([0.0, 1.0, 3.0])
    t = np.array([0.5, 0.9, 2.0, 3.0])
    commanded = np.array([[0.2, 0.01], [0.95, 0.3], [1.0, 1.5], [1.0, 2.0]])   # by time in intervals 0, 0, 1, 1
    assert_allclose(_progress(q, rows, t, commanded), [0.2, 0.95, 1.75, 2.0])


def test_tracking_is_the_distance_to_the_straight_path_per_interval():
    arm = ToyArm()
    q = np.array([[0.0, 0.3, 0.6, 0.0], [0.4, 0.3, 0.6, 0.0], [0.4, 0.5, 0.6, 0.0]])
    progress = np.array([0.0, 0.5, 1.0, 1.5, np.nan])
    planned = np.array([q[0], 0.5 * (q[0] + q[1]), q[1], 0.5 * (q[1] + q[2]), q[2]])
    executed = planned.copy()
    executed[1, 0] += 0.01                     # 0.01 rad off the path midway through interval 1
    executed[4, 0] += 1.0                      # off the plan (a pause): not counted
    deviation, lag = _tracking(arm, q, progress, executed)
    assert_allclose(lag, [0.0, 0.01, 0.0], atol=1e-12)
    tool = np.linalg.norm(arm.fk(executed[1])[:3, 3] - arm.fk(planned[1])[:3, 3])
    assert_allclose(deviation, [0.0, tool, 0.0], atol=1e-12)
    assert tool > 1e-3


def _zora_plan(jump: float = 0.0) -> Plan:
    home = np.asarray(zora_home_q(), float)
    s = np.linspace(0.0, 1.0, 31)[:, None]
    q = home + 0.5 * np.sin(np.pi * s) * np.array([0.6, -0.4, 0.5, 0.3, 0.4, 0.8])   # ≤ 0.2 rad/s per joint
    if jump:
        q[16:, 5] += jump                       # the wrist turns by `jump` rad within one 0.1 s slice
    return _plan(q)


@pytest.mark.slow
def test_the_tool_stays_on_the_checked_path_within_the_limits_and_across_a_jump():
    context = default_context("pick_and_place")
    smooth = execute(_zora_plan(), context)
    assert np.nanmax(smooth.tool_deviation) < 0.003 and np.nanmax(smooth.joint_lag) < 0.01
    jump = execute(_zora_plan(1.2), context)
    # the jump is slowed down (its interval takes longer than the demonstrated 0.1 s) but followed on its segment
    assert np.diff(jump.slice_times)[15] > 0.3
    assert np.nanmax(jump.tool_deviation) < 0.005
    # the logged PyBullet tip agrees with the measure: within 5 mm of the plan's tool at every slice it passed
    from dbnimit.robots import load

    chain = load("zora")
    at = np.searchsorted(jump.t, jump.slice_times[1:])
    planned = np.asarray(chain.fk(jump.q[at]), float)[:, :3, 3]
    assert np.max(np.linalg.norm(jump.tip[at, :3, 3] - planned, axis=1)) < 1e-3   # FK of the log = PyBullet's tip
    assert np.max(np.linalg.norm(planned - np.asarray(chain.fk(_zora_plan(1.2).q[1:]))[:, :3, 3], axis=1)) < 0.005


def test_torque_aware_timing_keeps_a_weak_arm_on_its_path():
    from dbnimit.execution.timing import retime_intervals
    from dbnimit.sim import World
    from dbnimit.sim.dynamics import joint_torques, torque_stretch

    q = np.zeros((11, 7))
    q[:, 0] = np.linspace(0.0, 1.5, 11)         # the Panda turns about its base 1.5 rad in 1 s, arm stretched out
    q[:, 1], q[:, 3], q[:, 5] = 0.8, -0.5, 1.5
    errors, durations = [], []
    with World(robot="panda") as world:
        world._forces[0] *= 0.05                   # the base motor at 5 % of its effort limit (4.35 N·m)
        for stretch in (None, torque_stretch(world)):
            world.set_joint_positions(q[0])
            profile, _ = retime_intervals(q, 0.1, world.velocity_limits, world.acceleration_limits, world.timestep,
                                          stretch=stretch)
            worst = 0.0
            for k in range(1, len(profile.t)):
                world.command(profile.q[k], profile.qd[k])
                world.step()
                worst = max(worst, float(np.abs(world.joint_positions() - profile.q[k]).max()))
            errors.append(worst)
            durations.append(profile.duration)
        QDD = np.gradient(profile.qd, world.timestep, axis=0)
        zero = np.zeros_like(profile.q)
        dynamic = np.abs(joint_torques(world, profile.q, profile.qd, QDD) - joint_torques(world, profile.q, zero, zero))
        gravity = np.abs(joint_torques(world, profile.q, zero, zero))
        room = 0.8 * np.asarray(world._forces) - gravity
        assert np.all((dynamic[5:-5] <= room[5:-5] + 0.2) | (room[5:-5] <= 0))
    assert durations[1] > 1.2 * durations[0]
    assert errors[0] > 0.1 and errors[1] < 0.01     # measured: 0.44 rad behind without, 0.0014 rad with


def test_simulate_reports_the_tracking_of_a_run():
    from types import SimpleNamespace

    from dbnimit.commands.simulate import tracking_summary

    run = SimpleNamespace(tool_deviation=np.array([np.nan, 0.001, 0.004, 0.002]), joint_lag=np.array([0.0, 0.01, 0.02, 0.0]),
                          slice_times=np.array([0.5, 0.6, np.nan, 2.5]))
    assert tracking_summary(run) == pytest.approx({"tool_deviation_max_m": 0.004, "tool_deviation_median_m": 0.002,
                                                   "joint_lag_max_rad": 0.02, "executed_seconds": 2.0})
    nothing = tracking_summary(SimpleNamespace(tool_deviation=None, joint_lag=None, slice_times=np.full(3, np.nan)))
    assert set(nothing.values()) == {None}

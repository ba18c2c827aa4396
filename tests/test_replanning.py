"""Replanning a window (dbnimit.inference.replanning): a sphere appears on the path mid-run."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit.errors import ConfigError
from dbnimit.inference.judge import collision_free, constraints_met
from dbnimit.inference.problem import ObstacleData
from dbnimit.inference.replanning import Replanner, window_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import straight_skill_problem


def _appearing(replan_window: str = "window"):
    """A 30-slice pick-and-place on the toy arm, executed for 8 slices, then a 4 cm sphere on the path at slice 14
    (in transit)."""
    p = straight_skill_problem(L=30, settings=InferenceSettings(replan_window=replan_window))
    replanner = Replanner(p)
    rng = np.random.default_rng(0)
    for _ in range(8):
        replanner.step(replanner.planned(replanner.time) + rng.normal(0.0, 1e-3, p.n))
    before = replanner.estimate()
    on_path = p.kin.evaluate(before[14:15]).p[0]
    sphere = ObstacleData("sphere", on_path + [0.0, 0.0, 0.01], radius=0.04, label="appeared")
    assert not collision_free(p.with_obstacles([sphere]), before)
    replanner.add_obstacle(sphere)
    return replanner, before


def test_the_replanned_window_leaves_executed_slices_and_the_rest_of_the_plan_untouched():
    replanner, before = _appearing()
    executed = np.stack([replanner.executed[t] for t in range(8)])
    Q = replanner.replan()
    last = replanner.replans[-1]
    a, b = last.window
    assert last.start == 7 and 7 <= a < b < replanner.problem.L - 1  # a window, not the remaining horizon
    assert_allclose(Q[:8], executed, atol=0.0)  # executed slices exactly as measured
    outside = np.r_[0:a + 1, b:replanner.problem.L]
    assert_allclose(Q[outside], before[outside], atol=0.0)  # the rest of the plan held, the window's ends included
    assert np.max(np.abs(Q[a:b] - before[a:b])) > 0.02  # the window went around the sphere
    assert last.collision_free and collision_free(replanner.problem, Q)
    assert last.constraints_met == constraints_met(replanner.problem, Q)
    end = replanner.run()
    assert_allclose(end[:8], executed, atol=0.0)
    assert collision_free(replanner.problem, end)


def test_window_and_tail_replans_both_clear_the_sphere_and_the_window_solves_fewer_slices():
    """The whole remaining horizon (replan_window: tail, the previous behaviour) as the reference: both clear, both
    keep the executed slices."""
    window, _ = _appearing("window")
    tail, _ = _appearing("tail")
    Qw, Qt = window.replan(), tail.replan()
    assert collision_free(window.problem, Qw) and collision_free(tail.problem, Qt)
    assert tail.replans[-1].window == (7, tail.problem.L - 1)
    a, b = window.replans[-1].window
    assert b - a < tail.problem.L - 1 - 7
    assert_allclose(Qw[:8], Qt[:8], atol=0.0)


def test_window_problem_holds_both_ends():
    p = straight_skill_problem(L=20)
    Q = Replanner(p).plan
    part = window_problem(p, 5, 12, Q[5], Q[12])
    assert part.L == 8
    assert_allclose(part.start_q, Q[5])
    assert_allclose(part.joint_mean[-1], Q[12])
    assert np.all(part.joint_var[-1] <= p.settings.start_sigma ** 2) and np.all(np.isinf(part.joint_var[:-1]))
    assert_allclose(part.relations[0].mean, p.relations[0].mean[5:13])
    assert window_problem(p, 5, 19, Q[5]).L == 15  # to the end of the horizon: the last slice is free


def test_replanning_settings_are_checked():
    with pytest.raises(ConfigError, match="replan_window"):
        InferenceSettings(replan_window="bubble")
    with pytest.raises(ConfigError, match="isam2_execution_skip"):
        InferenceSettings(isam2_execution_skip=0)

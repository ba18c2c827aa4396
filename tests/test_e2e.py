"""End to end at reduced size: HAL demonstrations → learn → reproduce on Zora in a new context → PyBullet.

Ground-truth demonstrations (no rendering) keep most of these to seconds each; the rendered + perceived
chain runs once to success (pick-and-place, 4 demonstrations) and once through the command (in this process,
conftest.py's ``run_cli``) for its summary and files.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from dbnimit import pipeline
from dbnimit.execution import sample_contexts
from dbnimit.bench._scenes import column_obstacles

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("task, n_demos", [("pick_and_place", 4), ("pouring", 4), ("whiteboard", 2)])
def test_task_succeeds_in_a_new_context(task, n_demos):
    context = sample_contexts(task, 1, seed=11)[0]
    result = pipeline.run(task, n_demos=n_demos, render=False, video=False, progress=False, context=context)
    assert result.outcome.success, result.outcome.metrics
    if task != "whiteboard":
        assert result.execution.grasped
    assert set(result.stages) == set(pipeline.STAGES)


def test_pick_and_place_succeeds_from_perceived_demonstrations():
    """The whole chain from rendered frames: 4 HAL demonstrations at 5 fps, ArUco perception (the box's
    hidden frames filled from the hand), learn, reproduce on Zora in a new context, PyBullet."""
    context = sample_contexts("pick_and_place", 1, seed=11)[0]
    result = pipeline.run("pick_and_place", n_demos=4, render=True, video=False, progress=False, context=context,
                          compare_truth=False)
    assert result.perception["position_error_mm_median"] < 10.0
    assert result.execution.grasped
    assert result.outcome.success, result.outcome.metrics
    assert result.outcome.metrics["place_error_m"] < 0.02


def test_pick_and_place_around_the_column_without_collision():
    """The column between pick and place (fig 6.7): plan and simulated motion keep clear of it and the
    object still ends on the target."""
    base = sample_contexts("pick_and_place", 1, seed=12)[0]
    # scenes.py's column: 6 cm beyond the straight transport path, in the way of the gripper and the box
    obstacles = column_obstacles(pick=base.position("object"), place=base.position("target") + [0, 0, 0.04])
    context = base.with_obstacles(obstacles, "column")
    result = pipeline.run("pick_and_place", render=False, video=False, progress=False, context=context)
    assert result.plan.success["collision_free"] and result.plan.min_clearance > 0.0
    assert result.outcome.metrics["collision_free"], result.outcome.metrics
    assert result.outcome.metrics["min_obstacle_distance_m"] > 0.0
    assert result.outcome.success, result.outcome.metrics


def test_demo_command_writes_summary_and_figures(tmp_path, run_cli):
    out = tmp_path / "demo"
    proc = run_cli("demo", "pick_and_place", "--demos", "1", "--quiet", "--out", out, cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr[-2000:]     # 1 = the chain ran and the task failed
    summary = json.loads((out / "summary.json").read_text())
    assert (proc.returncode == 0) == summary["success"]
    for key in ("task", "success", "seconds_total", "stages", "perception"):
        assert key in summary
    assert set(summary["stages"]) == set(pipeline.STAGES)
    assert summary["stages"]["render"] > 0 and summary["stages"]["perceive"] > 0
    assert np.isfinite(summary["perception"]["position_error_mm_median"])
    assert summary["perception"]["angle_error_deg_median"] < 10.0
    assert summary["perception"]["orientation_flips"] == 0     # > 10 deg jumps the truth does not make
    assert summary["seconds_total"] == pytest.approx(sum(summary["stages"].values()))
    for name in ("dbn.png", "trajectory.png", "reproduction.gif", "plan.npz", "scene.yaml"):
        assert (out / name).stat().st_size > 0, name
    assert list((out / "constraints").glob("*.png"))
    # the stages run alone on the files the demo wrote: reproduce, then simulate
    plan = tmp_path / "again.npz"
    skill = next(out.glob("*.skill.npz"))
    r = run_cli("reproduce", skill, "--scene", out / "scene.yaml", "-o", plan)
    assert r.returncode == 0, r.stderr[-2000:]
    s = run_cli("simulate", plan, "--scene", out / "scene.yaml", "--json", tmp_path / "outcome.json")
    assert s.returncode in (0, 1), s.stderr[-2000:]          # 1 = ran, task failed
    outcome = json.loads((tmp_path / "outcome.json").read_text())
    assert outcome["task"] == "pick_and_place" and (s.returncode == 0) == outcome["success"]


def test_whiteboard_keeps_off_the_forbidden_patch():
    from dbnimit.execution import default_context
    from dbnimit.execution.contexts import with_patch

    context = with_patch(default_context("whiteboard"))
    assert context.virtual_obstacles                         # the patch lives in the robot's model (§6.3.2)
    result = pipeline.run("whiteboard", render=False, video=False, progress=False, context=context)
    m = result.outcome.metrics
    assert m["forbidden_wiped"] <= 0.05, m
    assert m["coverage"] >= 0.9, m
    assert result.plan.success["collision_free"]             # at slices and midpoints (docs/inference.md)
    # between slices a fast wrist turn can sweep the robot's model into the patch's volume, which the
    # midpoint check misses: measured, not asserted (docs/benchmarks.md, "Tasks")

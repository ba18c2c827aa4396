"""A new robot end to end at reduced size: HAL demonstrations → learn (task space) → reproduce on the xArm 6
or the Panda in a new context → PyBullet on that robot; and `dbnimit demo --robot`, then `reproduce` and
`simulate` on the files it wrote, running on the robot the plan names."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dbnimit import pipeline, robots
from dbnimit.execution import sample_contexts

pytestmark = pytest.mark.slow


def test_pick_and_place_on_the_xarm6_in_a_new_context():
    context = sample_contexts("pick_and_place", 1, seed=11)[0]
    result = pipeline.run("pick_and_place", n_demos=4, render=False, video=False, progress=False, context=context,
                          robot="xarm6")
    xarm = robots.load("xarm6")
    assert result.plan.q.shape[1] == xarm.n == 6 and result.plan.extras["robot"] == "xarm6"
    # the simulated tip is the xArm's tool frame where the plan put it, not Zora's
    assert np.abs(result.execution.q[0] - result.plan.q[0]).max() < 1e-3
    assert result.execution.grasped
    assert result.outcome.success, result.outcome.metrics
    assert result.outcome.metrics["place_error_m"] < 0.02


def test_demo_command_on_the_panda_then_reproduce_and_simulate(tmp_path, run_cli):
    out = tmp_path / "demo"
    proc = run_cli("demo", "whiteboard", "--robot", "panda", "--demos", "2", "--no-render", "--no-video", "--quiet",
                   "--out", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-1500:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["robot"] == "panda" and summary["success"]
    assert "on panda" in proc.stdout
    plan = tmp_path / "again.npz"
    r = run_cli("reproduce", out / "whiteboard.skill.npz", "--scene", out / "scene.yaml", "-o", plan)
    assert r.returncode == 0, r.stderr[-2000:]
    s = run_cli("simulate", plan, "--scene", out / "scene.yaml", "--json", tmp_path / "outcome.json")
    assert s.returncode == 0, s.stdout[-1000:] + s.stderr[-2000:]
    assert json.loads((tmp_path / "outcome.json").read_text())["success"]


def test_demo_rejects_an_unknown_robot(tmp_path, run_cli):
    proc = run_cli("demo", "--robot", "r2d2", "--out", tmp_path / "o", cwd=tmp_path)
    assert proc.returncode == 2 and "--robot: expected one of" in proc.stderr and "panda" in proc.stderr

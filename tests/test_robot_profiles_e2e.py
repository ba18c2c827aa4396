"""A new robot end to end at reduced size: HAL demonstrations → learn (task space) → reproduce on the xArm 6
or the Panda in a new context → PyBullet on that robot; and `dbnimit demo --robot`, then `reproduce` and
`simulate` on the files it wrote, running on the robot the plan names."""

from __future__ import annotations

import json
import subprocess
import sys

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


def test_demo_command_on_the_panda_then_reproduce_and_simulate(tmp_path):
    out = tmp_path / "demo"
    cmd = [sys.executable, "-m", "dbnimit.cli"]
    proc = subprocess.run(cmd + ["demo", "whiteboard", "--robot", "panda", "--demos", "2", "--no-render", "--no-video",
                                 "--quiet", "--out", str(out)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-1500:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["robot"] == "panda" and summary["success"]
    assert "on panda" in proc.stdout
    plan = tmp_path / "again.npz"
    r = subprocess.run(cmd + ["reproduce", str(out / "whiteboard.skill.npz"), "--scene", str(out / "scene.yaml"),
                              "-o", str(plan)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    s = subprocess.run(cmd + ["simulate", str(plan), "--scene", str(out / "scene.yaml"), "--json",
                              str(tmp_path / "outcome.json")], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert s.returncode == 0, s.stdout[-1000:] + s.stderr[-2000:]
    assert json.loads((tmp_path / "outcome.json").read_text())["success"]


def test_demo_rejects_an_unknown_robot(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "dbnimit.cli", "demo", "--robot", "r2d2", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 2 and "--robot: expected one of" in proc.stderr and "panda" in proc.stderr

"""The worked example of docs/new_factor.md, run from the page itself: a minimum-height factor type."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

import dbnimit.factors as factors
from dbnimit import Demonstration, Scene, Task, Trajectory
from dbnimit.factors import SliceContext
from dbnimit.inference.adapter import from_skill
from dbnimit.inference.settings import DEFAULT_FACTORS, InferenceSettings
from dbnimit.learning import learn
from dbnimit.reproduction import reproduce

DOC = Path(__file__).resolve().parents[1] / "docs" / "new_factor.md"


def _install(name: str, tmp_path, monkeypatch):
    """The page's code block ``file=NAME.py`` installed as the factor module dbnimit.factors.NAME."""
    text = DOC.read_text()
    code = re.search(rf"```python file={name}.py\n(.*?)```", text, re.S).group(1)
    (tmp_path / f"{name}.py").write_text(code)
    monkeypatch.setattr(factors, "__path__", [*factors.__path__, str(tmp_path)])
    monkeypatch.delitem(sys.modules, f"dbnimit.factors.{name}", raising=False)
    assert name in factors.available()
    return factors.get(name)


@pytest.fixture
def min_height(tmp_path, monkeypatch):
    yield _install("min_height", tmp_path, monkeypatch)
    sys.modules.pop("dbnimit.factors.min_height", None)


@pytest.fixture
def end_configuration(tmp_path, monkeypatch):
    yield _install("end_configuration", tmp_path, monkeypatch)
    sys.modules.pop("dbnimit.factors.end_configuration", None)


def _skill():
    task = Task.from_dict({"name": "reach_low", "robot": "point", "dim": 3, "objects": ["target"],
                           "relations": [{"object": "target", "reference": "initial", "frame": "world"}],
                           "alignment": {"method": "none"}, "reproduction": {"steps": 30}}, source="test")
    rng = np.random.default_rng(0)
    demos = []
    for k in range(3):
        target = np.array([0.5, 0.0, 0.3]) + rng.normal(0, 0.01, 3)
        s = np.linspace(0, 1, 40)[:, None]
        path = (1 - s) * (np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.02, 3)) + s * target
        demos.append(Demonstration(t=np.linspace(0, 4, 40), effector=Trajectory(position=path),
                                   objects={"target": Trajectory(position=target)}, name=f"d{k}"))
    return learn(task, demos)


def _settings(with_factor: bool) -> InferenceSettings:
    names = DEFAULT_FACTORS + (("min_height",) if with_factor else ())
    return InferenceSettings(factors=names, factor_params={"min_height": {"height": 0.1, "sigma": 0.002}} if with_factor
                             else {})


def test_min_height_jacobian_matches_central_differences(min_height):
    skill = _skill()
    scene = Scene(objects={"target": [0.5, 0.0, 0.0]})
    problem = from_skill(skill, scene, settings=_settings(True))
    (term,) = min_height.build(problem)
    Q = np.column_stack([np.linspace(0, 0.5, problem.L), np.zeros(problem.L), np.linspace(0.3, -0.05, problem.L)])
    r, J = term.evaluate(SliceContext(Q=Q, idx=np.arange(problem.L), kin=problem.kin.evaluate(Q)))
    assert r.shape == (problem.L, 1) and np.any(r > 0) and np.any(r == 0)
    eps = 1e-6
    for j in range(problem.n):
        dQ = np.zeros_like(Q)
        dQ[:, j] = eps
        rp, _ = term.evaluate(SliceContext(Q=Q + dQ, idx=np.arange(problem.L), kin=problem.kin.evaluate(Q + dQ)))
        rm, _ = term.evaluate(SliceContext(Q=Q - dQ, idx=np.arange(problem.L), kin=problem.kin.evaluate(Q - dQ)))
        away = np.abs(Q[:, 2] - 0.1) > 1e-4            # the hinge's kink is not differentiable
        assert_allclose(J[away, 0, j], ((rp - rm) / (2 * eps))[away, 0], atol=1e-5)


def test_min_height_keeps_the_effector_above_the_height(min_height):
    skill = _skill()
    scene = Scene(objects={"target": [0.5, 0.0, 0.0]}, start_effector=[0.0, 0.0, 1.0])
    without = reproduce(skill, scene, method="batch", settings=_settings(False))
    with_it = reproduce(skill, scene, method="batch", settings=_settings(True))
    assert without.effector[-1, 2] < 0.05                    # the learned relation goes down to the target
    assert with_it.effector[:, 2].min() > 0.1 - 0.005        # the hinge holds it at the height
    assert "min_height" in with_it.residuals and "min_height" not in without.residuals
    assert with_it.nll_terms.get("min_height", 0.0) >= 0.0


def test_the_gtsam_factor_example_ends_the_motion_where_asked_on_both_gtsam_engines(end_configuration):
    from dbnimit.errors import ConfigError

    skill = _skill()
    scene = Scene(objects={"target": [0.5, 0.0, 0.3]}, start_effector=[0.0, 0.0, 1.0])
    q_end = np.array([0.3, 0.2, 0.6])  # point mode: q is the effector position
    sigma = 1e-5  # far tighter than the learned relation it overrides

    def settings(solver: str) -> InferenceSettings:
        return InferenceSettings(factors=DEFAULT_FACTORS + ("end_configuration",), solver=solver,
                                 factor_params={"end_configuration": {"q": tuple(q_end), "sigma": sigma}})

    free = reproduce(skill, scene, method="batch")
    assert np.linalg.norm(free.effector[-1] - q_end) > 0.2  # the learned motion ends elsewhere
    for method in ("batch", "incremental"):
        plan = reproduce(skill, scene, method=method, settings=settings("gtsam"))
        assert np.linalg.norm(plan.effector[-1] - q_end) < 0.01
        expected = 0.5 * float(np.sum(((plan.effector[-1] - q_end) / sigma) ** 2))  # by hand, not by gtsam
        assert plan.nll_terms["end_configuration"] == pytest.approx(expected, rel=1e-9)
    with pytest.raises(ConfigError, match="end_configuration.*solver: gtsam"):
        reproduce(skill, scene, method="batch", settings=settings("numpy"))

"""Task schema: defaults, YAML loading, and one error per kind naming the file and the key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from dbnimit import ConfigError, Task
from dbnimit.task import EFFECTOR

ROOT = Path(__file__).resolve().parents[1]

BASE = {
    "name": "reach",
    "robot": "point",
    "dim": 2,
    "objects": ["start", {"name": "target", "moving": False}],
    "relations": [{"object": "target", "frame": "object"}],
}


def with_(**changes):
    d = {**BASE, **changes}
    return {k: v for k, v in d.items() if v is not None}


def test_defaults_and_round_trip():
    task = Task.from_dict(BASE)
    assert task.is_point and task.dim == 2
    assert task.object_names == ("start", "target")
    rel = task.relations[0]
    assert (rel.reference, rel.frame, rel.dims) == ("live", "object", "position")
    assert task.alignment.method == "dtw" and task.alignment.signals == ("effector",)
    assert math.isclose(task.kernel.variance_floor.angle, math.radians(0.5) ** 2)
    assert Task.from_dict(task.to_dict()) == Task.from_dict(BASE)


def test_load_yaml_with_on_off_and_seconds(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text(
        "name: pick\nrobot: zora\nobjects: [mug, {name: target, moving: false}]\n"
        "relations:\n  - {object: mug, reference: 1.5, frame: object, dims: pose}\n"
        "joint_constraints: on\nalignment: {method: ddtw, signals: [effector, mug, joints], band: 0.2}\n"
        "kernel: {bandwidth: 0.1, variance_floor: {position: 4.0e-6}}\n"
        "reproduction: {method: incremental, steps: 50, obstacles: {margin: 0.03}}\n"
    )
    task = Task.load(path)
    assert task.joint_constraints is True and task.dim == 3
    assert task.relations[0].reference == 1.5 and task.relations[0].key == "mug@1.5s/object/pose"
    assert task.alignment.band == 0.2 and task.kernel.variance_floor.position == 4e-6
    assert task.reproduction.steps == 50 and task.reproduction.obstacles.margin == 0.03
    assert task.source == str(path)


@pytest.mark.parametrize(
    "changes, key, expected",
    [
        ({"colour": "red"}, "colour", "unknown key"),
        ({"robot": "r2d2"}, "robot", "ending in .urdf"),
        ({"robot": "missing.urdf"}, "robot", "not found"),
        ({"dim": 4}, "dim", "2 or 3"),
        ({"robot": "zora", "dim": 2}, "dim", "robot: point only"),
        ({"relations": [{"object": "target", "frame": "obj"}]}, "relations[0].frame", "'world' or 'object', got 'obj'"),
        ({"relations": [{"object": "cup"}]}, "relations[0].object", "declared object"),
        ({"relations": [{"object": "target", "dims": "angle"}]}, "relations[0].dims", "'position' or 'pose'"),
        ({"relations": [{"object": "target", "reference": "final"}]}, "relations[0].reference", "'live' or 'initial'"),
        ({"relations": [{"object": "target", "reference": -1}]}, "relations[0].reference", ">= 0"),
        ({"relations": [{"object": "target", "refrence": "live"}]}, "relations[0].refrence", "unknown key"),
        ({"relations": [{"object": EFFECTOR, "reference": "live"}]}, "relations[0].reference", "'initial'"),
        ({"relations": [{"object": "target"}, {"object": "target"}]}, "relations[1]", "not listed before"),
        ({"relations": []}, "relations", "at least one"),
        ({"objects": ["a", "a"], "relations": [{"object": "a"}]}, "objects[1]", "not declared before"),
        ({"objects": [{"name": "a", "moving": "maybe"}], "relations": [{"object": "a"}]}, "objects[0].moving", "true or false"),
        ({"joint_constraints": "on"}, "joint_constraints", "robot: point"),
        ({"joint_constraints": "sometimes"}, "joint_constraints", "'on' or 'off'"),
        ({"alignment": {"method": "fastdtw"}}, "alignment.method", "'dtw' or 'ddtw' or 'none'"),
        ({"alignment": {"signals": ["joints"]}}, "alignment.signals[0]", "'effector'"),
        ({"alignment": {"band": 1.5}}, "alignment.band", "fraction"),
        ({"kernel": {"bandwidth": 0}}, "kernel.bandwidth", "> 0"),
        ({"kernel": {"bandwidth": 0.1, "variance_floor": {"pos": 1e-6}}}, "kernel.variance_floor.pos", "unknown key"),
        ({"reproduction": {"method": "magic"}}, "reproduction.method", "'batch'"),
        ({"reproduction": {"steps": 1}}, "reproduction.steps", "integer >= 2"),
        ({"reproduction": {"obstacles": {"sigma": -1}}}, "reproduction.obstacles.sigma", "> 0"),
        ({"reproduction": {"factors": {"a": 1}}}, "reproduction.factors", "a list of factor types"),
        ({"reproduction": {"factors": ["motion", "min_hieght"]}}, "reproduction.factors[1]",
         "unknown factor type 'min_hieght'; expected one of the available types: "),
    ],
)
def test_errors_name_file_key_and_expectation(changes, key, expected):
    with pytest.raises(ConfigError) as info:
        Task.from_dict(with_(**changes), source="tasks/x.yaml")
    message = str(info.value)
    assert message.startswith(f"tasks/x.yaml: {key}"), message
    assert expected in message, message


def test_yaml_file_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match="bad.yaml: invalid YAML"):
        Task.load(bad)
    with pytest.raises(ConfigError, match="nope.yaml: file not found"):
        Task.load(tmp_path / "nope.yaml")
    top = tmp_path / "list.yaml"
    top.write_text("- a\n- b\n")
    with pytest.raises(ConfigError, match="list.yaml: <top level>: expected a mapping"):
        Task.load(top)


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "tasks").glob("*.yaml")))
def test_shipped_task_files_load(name):
    task = Task.load(ROOT / "tasks" / f"{name}.yaml")
    assert task.name


def test_reproduction_factors_round_trip_and_default_to_none():
    assert Task.from_dict(BASE).reproduction.factors == ()
    task = Task.from_dict(with_(reproduction={"factors": ["obstacle", "motion", "obstacle"]}))
    assert task.reproduction.factors == ("obstacle", "motion")
    assert Task.from_dict(task.to_dict()) == task


@pytest.fixture
def min_height_factor(tmp_path, monkeypatch):
    """The worked example of docs/new_factor.md installed as dbnimit.factors.min_height (as in
    tests/test_new_factor_example.py)."""
    import re
    import sys

    import dbnimit.factors as factors

    code = re.search(r"```python file=min_height.py\n(.*?)```", (ROOT / "docs" / "new_factor.md").read_text(), re.S)
    (tmp_path / "min_height.py").write_text(code.group(1))
    monkeypatch.setattr(factors, "__path__", [*factors.__path__, str(tmp_path)])
    monkeypatch.delitem(sys.modules, "dbnimit.factors.min_height", raising=False)
    yield "min_height"
    sys.modules.pop("dbnimit.factors.min_height", None)


def test_a_task_naming_an_extra_factor_type_gets_it_in_the_problem(min_height_factor):
    import numpy as np

    from dbnimit import Demonstration, Scene, Trajectory, learn
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.settings import DEFAULT_FACTORS

    def task(factors):
        return Task.from_dict({"name": "reach_low", "robot": "point", "dim": 3, "objects": ["target"],
                               "relations": [{"object": "target", "reference": "initial"}],
                               "alignment": {"method": "none"}, "reproduction": {"steps": 20, "factors": factors}},
                              source="tasks/reach_low.yaml")

    s = np.linspace(0, 1, 30)[:, None]
    demos = [Demonstration(t=np.linspace(0, 3, 30), effector=Trajectory(position=(1 - s) * [0, 0, 1.0] + s * [0.5, 0, k]),
                           objects={"target": Trajectory(position=[0.5, 0, k])}, name=f"d{i}")
             for i, k in enumerate((0.28, 0.3, 0.32))]
    scene = Scene(objects={"target": [0.5, 0.0, 0.3]}, start_effector=[0.0, 0.0, 1.0])
    problem = from_skill(learn(task([min_height_factor]), demos), scene)
    assert problem.settings.factors == DEFAULT_FACTORS + ("min_height",)
    assert "min_height" in [term.name for term in problem.slice_terms]
    assert "min_height" in problem.groups()
    plain = from_skill(learn(task(None), demos), scene)
    assert "min_height" not in [term.name for term in plain.slice_terms]

"""bench recognize --tasks: the bookkeeping of the task study (confusion, none of these, applicable skills), on
small synthetic tasks standing in for the perceived demonstrator runs (rendering and perception are not exercised)."""

from __future__ import annotations

import numpy as np
import pytest

import dbnimit as dbn
from dbnimit.bench import _recognize_tasks
from dbnimit.demonstration import Demonstration, Trajectory

T = 60


def _task(name: str, objects: list[str]):
    return dbn.Task.from_dict({
        "name": name, "robot": "point", "dim": 2, "objects": objects,
        "relations": [{"object": o, "reference": "initial"} for o in objects],
        "alignment": {"method": "none"}, "kernel": {"bandwidth": 0.03, "variance_floor": {"position": 1e-4}},
        "reproduction": {"method": "fusion", "steps": 50}})


def _path(kind: str, rng: np.random.Generator) -> np.ndarray:
    s = np.linspace(0, 1, T)
    x = np.stack([4 * s, 0.2 * s], axis=1) if kind != "arc" else np.stack([2 - 2 * np.cos(np.pi * s), 2 * np.sin(np.pi * s)], axis=1)
    return x + rng.normal(0, 0.05, x.shape) + rng.normal(0, 0.2, 2)


TASKS = {"line": ["start", "end"], "arc": ["start", "end"], "cup": ["cup"]}


def _fake_perceived(name: str, n: int, seed: int):
    rng = np.random.default_rng([list(TASKS).index(name), seed])
    demos = []
    for i in range(n):
        x = _path(name, rng)
        objects = {"start": Trajectory(x[0]), "end": Trajectory(x[-1])} if name != "cup" else {"cup": Trajectory(x[-1])}
        demos.append(Demonstration(np.linspace(0, 2, T), effector=Trajectory(x), objects=objects, name=f"{name}_{seed}_{i}"))
    return _task(name, TASKS[name]), demos, True


def test_task_study_counts_recognition_none_and_applicable_skills(monkeypatch):
    monkeypatch.setattr(_recognize_tasks, "perceived_demos", _fake_perceived)
    out = _recognize_tasks.task_folds(["line", "arc", "cup"], seed=0, new=3, alpha=0.05, demos=6)
    assert out["tasks"] == ["line", "arc", "cup"] and out["folds"] == 9
    assert out["accuracy"] == 1.0
    dtw = np.asarray(out["dtw_confusion"])       # the cup's path is a line too: 1-NN on paths alone may confuse them
    assert dtw[1].tolist() == [0, 3, 0] and out["dtw_accuracy"] == np.trace(dtw) / 9
    assert np.asarray(out["confusion"]).shape == (3, 4) and np.asarray(out["confusion"]).sum() == 9
    assert out["mean_applicable_skills"] == (3 * 2 + 3 * 2 + 3 * 1) / 9     # cup's demos fit no start/end skill
    assert out["true_none_per_task"]["cup"] == 1.0                           # no skill applies once cup is removed
    assert out["true_none_per_task"]["line"] == 1.0 and out["true_none_per_task"]["arc"] == 1.0
    assert out["false_none"] == pytest.approx(1.0 - out["recognised"])

"""The examples gallery (examples/, docs/examples.md): every script runs at reduced size and writes its figure."""

from __future__ import annotations

import copy
import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DOC = Path(__file__).resolve().parents[1] / "docs" / "examples.md"


#: skills learned by examples/_common.py's hal_skill in this session, by its arguments (see ``example``)
_HAL_SKILLS: dict = {}


@pytest.fixture
def example(monkeypatch):
    """``example(name)``: import examples/NAME.py afresh. Its ``_common.hal_skill`` learns each (task, demos, seed)
    once per session (obstacle_plan and replan both learn pick-and-place from 4 runs; the runs were most of their
    time) and hands every caller its own copy."""
    monkeypatch.syspath_prepend(str(EXAMPLES))

    def load(name: str):
        sys.modules.pop(name, None)
        common = importlib.import_module("_common")
        learn = common.hal_skill

        def hal_skill(task_name: str, demos: int, seed: int = 0):
            key = (task_name, demos, seed)
            if key not in _HAL_SKILLS:
                _HAL_SKILLS[key] = learn(task_name, demos, seed)
            return copy.deepcopy(_HAL_SKILLS[key])

        monkeypatch.setattr(common, "hal_skill", hal_skill)
        return importlib.import_module(name)

    yield load
    sys.modules.pop("_common", None)


@pytest.fixture(scope="module")
def letters(pbdlib_data):
    """The real pbdlib letters (A and G, converted from the upstream files in tests/data)."""
    return pbdlib_data


def _figure_ok(path: Path) -> None:
    with Image.open(path) as image:
        pixels = np.asarray(image.convert("L"))
    assert pixels.shape[0] > 200 and pixels.shape[1] > 200
    assert pixels.std() > 10                              # something drawn, not a blank canvas


def test_every_example_is_in_the_gallery_page_with_its_figure():
    text = DOC.read_text()
    for script in sorted(EXAMPLES.glob("[!_]*.py")):
        assert f"examples/{script.name}" in text, f"docs/examples.md does not list {script.name}"
    for figure in ("letter_G.png", "obstacle_plan.png", "replan.png", "new_factor.png", "sweep.png"):
        assert figure in text


def test_learn_letters(example, letters, tmp_path):
    out = example("learn_letters").main(["--data", str(letters), "--demos", "6", "--out", str(tmp_path)])
    _figure_ok(out["figure"])
    assert out["endpoint"] < 0.5 and 0 < out["rmse"] < 3.0       # data units (the letters span about ±10)


@pytest.fixture
def plane_side_installed(tmp_path, monkeypatch):
    """The example plug-in package as pip would leave it installed: its source on sys.path and a dist-info
    with its entry point (tests/test_plugins.py installs it with pip for real)."""
    from dbnimit import plugins

    info = tmp_path / "site" / "dbnimit_plane_side-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: dbnimit-plane-side\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[dbnimit.factors]\nplane_side = dbnimit_plane_side.plane_side\n")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    monkeypatch.syspath_prepend(str(EXAMPLES / "plane_side"))
    plugins.refresh()
    yield
    plugins.refresh()


def test_new_factor_keeps_the_letter_above_the_floor(example, letters, plane_side_installed, tmp_path):
    out = example("new_factor").main(["--data", str(letters), "--demos", "6", "--out", str(tmp_path)])
    _figure_ok(out["figure"])
    assert out["below_free"] > 1.0                              # the floor cuts through the free reproduction
    assert out["below_walled"] < 0.1 * out["below_free"]         # a soft hinge: a small remainder, σ = 0.05


@pytest.mark.slow
def test_obstacle_plan(example, tmp_path):
    out = example("obstacle_plan").main(["--demos", "4", "--out", str(tmp_path)])
    _figure_ok(out["figure"])
    sphere, free, plan = out["sphere"], out["free"], out["plan"]
    d_free = np.linalg.norm(free.effector - sphere.center, axis=1).min()
    d_plan = np.linalg.norm(plan.effector - sphere.center, axis=1).min()
    assert d_free < 1e-9 < sphere.radius < d_plan                # placed on the free path; the plan goes around
    assert plan.success["collision_free"]


@pytest.mark.slow
def test_replan(example, tmp_path):
    out = example("replan").main(["--demos", "4", "--out", str(tmp_path)])
    _figure_ok(out["figure"])
    assert out["hit_before"] and out["collision_free"]
    k = out["executed"]
    np.testing.assert_allclose(out["Q"][:k], out["before"][:k], atol=1e-12)


@pytest.mark.slow
def test_run_sweep_as_a_script_on_two_workers(tmp_path):
    """As a user runs it (the spawn start method re-imports the script: its __main__ guard matters)."""
    run = subprocess.run([sys.executable, str(EXAMPLES / "run_sweep.py"), "--contexts", "1", "--methods", "batch",
                          "--workers", "2", "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-1500:]
    _figure_ok(tmp_path / "sweep.png")
    rows = (tmp_path / "sweep_summary.csv").read_text().splitlines()
    assert rows[0] == "method,settings,n,mean,stderr" and len(rows) == 3
    assert (tmp_path / "sweep-items.jsonl").read_text().count("\n") == 3   # header + 2 items

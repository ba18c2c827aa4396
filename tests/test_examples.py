"""The examples gallery (examples/, docs/examples.md): every script runs at reduced size and writes its figure."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from dbnimit.pbdlib import default_data_folder

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DOC = Path(__file__).resolve().parents[1] / "docs" / "examples.md"


@pytest.fixture
def example(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))

    def load(name: str):
        sys.modules.pop(name, None)
        return importlib.import_module(name)

    yield load
    sys.modules.pop("_common", None)


@pytest.fixture(scope="module")
def letters(tmp_path_factory):
    """The pbdlib data where it is (the shared folder), else a letter file of the same format: 10 noisy
    copies of a G-like stroke (from the top right anticlockwise round to the right, then in to the centre)."""
    found = default_data_folder()
    if found is not None and (found / "letters" / "G.npz").is_file():
        return found
    folder = tmp_path_factory.mktemp("pbdlib") / "letters"
    folder.mkdir()
    rng = np.random.default_rng(4)
    s = np.linspace(0.0, 1.0, 200)
    angle = 0.3 * np.pi + 1.7 * np.pi * np.minimum(s / 0.8, 1.0)
    radius = np.where(s < 0.8, 8.0, 8.0 * (1.0 - (s - 0.8) / 0.2 * 0.9))
    base = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    bulge = np.sin(np.pi * s)[None, :, None] * rng.normal(0, 1.0, (10, 1, 2))   # writers differ mid-stroke
    pos = base + bulge + rng.normal(0, 0.3, (10, 1, 2)) + rng.normal(0, 0.05, (10, 200, 2))
    np.savez(folder / "G.npz", t=s * 2.0, pos=pos)
    return folder.parent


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


def test_new_factor_keeps_the_letter_above_the_floor(example, letters, tmp_path):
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

"""dbnimit.sweep: the same records for any worker count and engine, in item order, resumable from the journal."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dbnimit.bench import real
from dbnimit.demonstration import Demonstration, Trajectory
from dbnimit.errors import ConfigError, DataError
from dbnimit.sweep import Journal, item_seed, make_items, run_items
from dbnimit.sweep.spec import spec_from_dict


def _letter_demos(n: int = 6, steps: int = 120) -> list[Demonstration]:
    """Noisy copies of one 2-D stroke (a loop then a line), each with constant start / end frames."""
    rng = np.random.default_rng(7)
    s = np.linspace(0.0, 1.0, steps)
    base = np.stack([4 * np.sin(2 * np.pi * s) + 3 * s, 6 * s - 3 + np.cos(3 * np.pi * s)], axis=1)
    demos = []
    for i in range(n):
        x = base + rng.normal(0, 0.3, 2) + rng.normal(0, 0.05, (steps, 2))
        demos.append(real.with_endpoint_frames(Demonstration(s * 2.0, effector=Trajectory(x), name=f"d{i}")))
    return demos


def _strip(records):
    """Records without their wall-clock fields (names ending in 'seconds'), the only ones that may differ."""
    return [{k: v for k, v in r.items() if not k.endswith("seconds")} for r in records]


@pytest.fixture(scope="module")
def groups():
    demos = _letter_demos()
    return {"a": demos, "b": demos[::-1][:5]}


def test_item_seeds_depend_on_the_key_alone():
    a = make_items([{"x": 1}, {"x": 2}, {"x": 3}], base_seed=5)
    b = make_items([{"x": 3}, {"x": 1}], base_seed=5)
    assert a[0].seed == b[1].seed and a[2].seed == b[0].seed
    assert len({i.seed for i in a}) == 3
    assert item_seed(5, "x=1") != item_seed(6, "x=1")
    with pytest.raises(ConfigError, match="repeats item 0"):
        make_items([{"x": 1}, {"x": 1}])


def test_records_equal_the_folds_computed_directly_in_item_order(groups):
    task = real.shipped_task("letters")
    out = real.leave_one_out_groups(task, groups, parallel={"workers": 2})
    for name, demos in groups.items():
        direct = [real.fold_row(task, demos, i) for i in range(len(demos))]
        assert out[name] == direct               # exact: the same computation in another process
        assert [r["name"] for r in out[name]] == [d.name for d in demos]


@pytest.mark.slow
def test_ray_gives_the_same_records_as_local_processes(groups):
    task = real.shipped_task("letters")
    local = real.leave_one_out_groups(task, groups, parallel={"workers": 1})
    on_ray = real.leave_one_out_groups(task, groups, parallel={"workers": 2, "ray": "local"})
    assert on_ray == local


def test_journal_resume_reuses_records_and_drops_a_torn_line(tmp_path, groups):
    task = real.shipped_task("letters")
    shared = {"task": task, "groups": groups, "options": {"regression": None, "method": "fusion",
                                                          "bandwidth_grid": None, "shrinkage_grid": None,
                                                          "ridge": None}}
    params = [{"group": g, "fold": i} for g, d in groups.items() for i in range(len(d))]
    items = make_items(params, base_seed=1)
    journal = tmp_path / "items.jsonl"
    first = run_items(real._fold_item, items[:4], shared, workers=1, journal=journal, progress=False)
    with open(journal, "ab") as f:
        f.write(b'{"key": "group=a/fold=4", "finger')          # a kill in the middle of a line
    lines_before = journal.read_text().count("\n")
    full = run_items(real._fold_item, items, shared, workers=2, journal=journal, progress=False)
    assert full[:4] == first                                     # reused (seconds included: not recomputed)
    assert journal.read_text().count("\n") == lines_before + len(items) - 4
    assert _strip(full) == _strip(run_items(real._fold_item, items, shared, workers=1, progress=False))
    again = run_items(real._fold_item, items, shared, workers=2, journal=journal, progress=False)
    assert again == full                                         # everything reused, nothing appended
    assert journal.read_text().count("\n") == lines_before + len(items) - 4
    # the same key with other parameters is recomputed, not reused
    changed = make_items([{**p, "extra": 1} for p in params[:1]], base_seed=1, keys=[items[0].key])
    assert Journal(journal).done(changed) == {}


def test_journal_refuses_a_foreign_file(tmp_path):
    path = tmp_path / "items.jsonl"
    path.write_text(json.dumps({"format": "something else"}) + "\n")
    with pytest.raises(DataError, match="not a dbnimit sweep journal"):
        Journal(path)


@pytest.mark.parametrize("change, match", [
    ({"colour": 1}, "unknown key"),
    ({"tasks": ["juggling"]}, "tasks: expected some of"),
    ({"methods": ["magic"]}, "methods: expected some of"),
    ({"settings": {"velocity_sigmaa": [1.0]}}, "settings.velocity_sigmaa: unknown inference setting"),
    ({"settings": {"velocity_sigma": ["fast"]}}, "settings.velocity_sigma: expected float"),
    ({"contexts": 0}, "contexts: expected a whole number"),
    ({"plot": {"by": ["colour"]}}, "plot.by: expected some of"),
])
def test_sweep_file_errors_name_the_file_and_key(change, match):
    spec = {"tasks": ["whiteboard"], "contexts": 2, **change}
    with pytest.raises(ConfigError, match=match) as info:
        spec_from_dict(spec, source="study.yaml")
    assert str(info.value).startswith("study.yaml: ")


def test_sweep_grid_is_every_combination_in_file_order():
    spec = spec_from_dict({"tasks": ["whiteboard"], "settings": {"velocity_sigma": [0.5, 1], "obstacle_margin": 0.04}})
    assert spec.setting_grid() == [{"velocity_sigma": 0.5, "obstacle_margin": 0.04},
                                   {"velocity_sigma": 1.0, "obstacle_margin": 0.04}]


SPEC = """format: dbnimit-sweep
version: 1
seed: 3
tasks: [whiteboard]
contexts: 2
methods: [batch, greedy]
settings:
  velocity_sigma: [0.5, 1.0]
simulate: false
"""
# simulate: false keeps the CLI sweep test to what it checks (interrupt, journal, resume, Ray equal to local): the
# PyBullet run of each item was two thirds of its cost; examples/run_sweep.py's test sweeps with simulation


def _sweep_cli(args, cwd, **kw):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(sys.executable).parent / "dbnimit"
    return subprocess.Popen([str(script), "sweep", *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


@pytest.mark.slow
def test_cli_sweep_interrupted_resumes_to_the_results_of_ray(tmp_path):
    """Ctrl-C during a 2-worker sweep (exit 130, finished items journaled), then a 1-worker run in the same
    folder completes it: its results.json equals a clean run on a local Ray, record for record."""
    import signal
    import time

    (tmp_path / "study.yaml").write_text(SPEC)
    out = tmp_path / "out"
    proc = _sweep_cli(["study.yaml", "-o", "out", "--workers", "2", "--quiet"], tmp_path,
                      preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    journal = out / "items.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and (not journal.exists() or journal.read_text().count("\n") < 3):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-800:]
    done = journal.read_text().count("\n") - 1
    assert 2 <= done < 8 and not (out / "results.json").exists()

    resumed = _sweep_cli(["study.yaml", "-o", "out", "--workers", "1", "--quiet"], tmp_path)
    stdout, err = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, err[-800:]
    assert journal.read_text().count("\n") - 1 == 8          # only the missing items were run
    on_ray = _sweep_cli(["study.yaml", "-o", "ray", "--ray", "--workers", "2", "--quiet"], tmp_path)
    _, err = on_ray.communicate(timeout=600)
    assert on_ray.returncode == 0, err[-800:]
    a = json.loads((out / "results.json").read_text())
    b = json.loads((tmp_path / "ray" / "results.json").read_text())
    assert len(a["results"]) == 8 and a["spec"] == b["spec"]
    assert _strip(a["results"]) == _strip(b["results"])
    keys = [(r["context"], r["method"], r["settings"]["velocity_sigma"]) for r in a["results"]]
    assert keys == sorted(keys, key=lambda k: (k[0], ["batch", "greedy"].index(k[1]), k[2]))  # the fixed order
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 9 and rows[0].startswith("task,variant,context,method,settings")
    assert (out / "summary.png").stat().st_size > 1000

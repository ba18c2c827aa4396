"""Fuzz suite of issue 13: generated YAML, arrays and corrupted files, and a corpus of bad files and
command lines. The property everywhere: a bad input is a DbnimitError (exit code 2, one line naming
the file), never another exception, a hang or a silently accepted value; a good input still works."""

from __future__ import annotations

import copy
import io
import json
import math
import os
import zipfile

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import dbnimit as dbn
from dbnimit import checks, robots, tasks
from dbnimit.cli import main
from dbnimit.errors import DbnimitError
from dbnimit.execution.scene_io import scene_from_dict
from dbnimit.fileio import load_npz, load_yaml, parse_yaml

EXAMPLES = int(os.environ.get("DBNIMIT_FUZZ_EXAMPLES", "100"))
"""Examples per generated test (100: the suite in well under 2 minutes; raise it for a longer hunt)."""
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])
FEW = settings(max_examples=max(EXAMPLES // 4, 10), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                       HealthCheck.too_slow])

TASK = yaml.safe_load(tasks.path("pick_and_place").read_text(encoding="utf-8"))
TASK["reproduction"].setdefault("factor_params", {"upright_carry": {"sigma": 0.01}})   # fuzzed too
SCENE = {"task": "pick_and_place",
         "objects": {"object": {"position": [0.47, -0.17, 0.79]}, "target": {"position": [0.47, 0.16, 0.75]}},
         "obstacles": [{"sphere": {"center": [0.56, 0.0, 0.9], "radius": 0.045}}], "start_q": "default"}


@pytest.fixture(scope="module")
def skill_file(tmp_path_factory, pick_and_place_files):
    """A small real skill (2 demonstrations of pick-and-place) written by the commands (once per session: conftest.py)."""
    root = pick_and_place_files(tmp_path_factory.mktemp("fuzz"))
    (root / "scene.yaml").write_text(yaml.safe_dump(SCENE))
    return root / "pp.skill.npz"


# --------------------------------------------------------------------------------------- YAML
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                    st.sampled_from(["on", "off", "1e-6", "-1", "0", "nan", ".inf", "live", "zora", "point", "x.urdf"]))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=12)


def _paths(d, prefix=()):
    """Every key path of a nested dict / list."""
    yield prefix
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _paths(v, prefix + (i,))


def _mutate(doc, path, value):
    """``doc`` with the value at ``path`` replaced (or the whole document when path is empty)."""
    if not path:
        return value
    doc = copy.deepcopy(doc)
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return doc


def _expect_clean(fn, *args, **kwargs):
    """fn's result, or None when it raised a DbnimitError; any other exception fails the test."""
    try:
        return fn(*args, **kwargs)
    except DbnimitError as exc:
        text = str(exc)
        assert text and "\n" not in text.strip(), text
        return None


@FUZZ
@given(data=st.data())
def test_mutated_task_dicts_are_validated(data, tmp_path):
    """Any value at any key of a real task file: a Task whose numbers are finite, or a ConfigError."""
    path = data.draw(st.sampled_from(list(_paths(TASK))))
    doc = _mutate(TASK, path, data.draw(values))
    file = tmp_path / "task.yaml"
    try:
        file.write_text(yaml.safe_dump(doc, allow_unicode=True), encoding="utf-8")
    except yaml.YAMLError:
        assume(False)
    task = _expect_clean(dbn.Task.load, file)
    if task is not None:
        assert 2 <= task.reproduction.steps <= 5000
        assert math.isfinite(task.kernel.bandwidth) and task.kernel.bandwidth > 0
        floor = task.kernel.variance_floor
        assert all(math.isfinite(v) and v > 0 for v in (floor.position, floor.angle, floor.joint, floor.grasp))


@FUZZ
@given(text=st.text(max_size=200))
def test_arbitrary_yaml_text(text):
    """Arbitrary text: parsed (plain data only) or a ConfigError naming the source."""
    doc = _expect_clean(parse_yaml, text, "fuzz.yaml")
    if doc is not None:
        _expect_clean(dbn.Task.from_dict, doc, "fuzz.yaml")
        _expect_clean(scene_from_dict, doc, "fuzz.yaml")


@FUZZ
@given(blob=st.binary(max_size=300))
def test_arbitrary_bytes_as_a_yaml_file(blob, tmp_path):
    """Binary, Latin-1 or truncated UTF-8 files: a ConfigError, never UnicodeDecodeError."""
    file = tmp_path / "blob.yaml"
    file.write_bytes(blob)
    _expect_clean(load_yaml, file)


@FUZZ
@given(key=st.sampled_from(["name", "robot", "kernel", "alignment", "reproduction", "relations"]),
       mode=st.sampled_from(["duplicate", "float"]),
       mantissa=st.integers(1, 9), exponent=st.integers(-9, 9))
def test_duplicate_keys_and_yaml12_floats(key, mode, mantissa, exponent):
    """A key given twice is always refused; 'NeM' floats are numbers (YAML 1.2), not strings."""
    if mode == "duplicate":
        text = f"{key}: 1\nother: 2\n{key}: 3\n"
        with pytest.raises(DbnimitError, match=f"{key}: expected each key once"):
            parse_yaml(text, "dup.yaml")
    else:
        value = parse_yaml(f"x: {mantissa}e{exponent}\n")["x"]
        assert isinstance(value, float) and value == pytest.approx(mantissa * 10.0 ** exponent)


@FUZZ
@given(data=st.data())
def test_mutated_scene_dicts(data):
    """Any value at any key of a scene file: a Context with finite 3-D positions, or a ConfigError."""
    path = data.draw(st.sampled_from(list(_paths(SCENE))))
    doc = _mutate(SCENE, path, data.draw(values))
    result = _expect_clean(scene_from_dict, doc, "scene.yaml")
    if result is not None:
        context, _ = result
        for p, q in context.objects.values():
            assert np.shape(p) == (3,) and np.all(np.isfinite(p)) and np.all(np.isfinite(q))
        for ob in context.obstacles:
            assert np.shape(ob.center) == (3,)


@FEW
@given(data=st.data())
def test_scene_checks_against_the_skill(skill_file, data):
    """Objects moved anywhere, start_q anything: check_scene accepts only reachable, above-table,
    obstacle-free placements and in-range starts, else a SceneError naming the scene file."""
    skill = dbn.Skill.load(skill_file)
    doc = copy.deepcopy(SCENE)
    name = data.draw(st.sampled_from(["object", "target"]))
    p = data.draw(st.lists(st.floats(-6, 6), min_size=3, max_size=3))
    doc["objects"][name]["position"] = p
    if data.draw(st.booleans()):
        doc["start_q"] = data.draw(st.lists(st.floats(-200, 200), min_size=1, max_size=7))
    context, start = scene_from_dict(doc, "s.yaml")
    try:
        checks.check_scene(skill, context, start, "s.yaml")
    except DbnimitError as exc:
        assert str(exc).startswith("s.yaml: ")
        return
    center, radius = checks.reach_sphere(robots.load("zora"))
    assert np.linalg.norm(np.asarray(p) - center) < radius + 0.5
    assert p[2] >= 0.74
    if isinstance(start, np.ndarray):
        assert start.shape == (6,) and np.all(np.abs(start) <= np.pi + 1e-6)


# -------------------------------------------------------------------------------------- arrays
special = st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 0.0, -1e-12, 1e308, 1e6])


@FUZZ
@given(data=st.data())
def test_skill_arrays_with_bad_values(skill_file, data, tmp_path):
    """NaN, inf, negative or zero values, wrong shapes or dtypes in any skill array: a DataError, or a
    skill whose means are finite and variances positive."""
    arrays = dict(np.load(skill_file, allow_pickle=False))
    key = data.draw(st.sampled_from(sorted(k for k in arrays if k != "metadata")))
    a = arrays[key].astype(float).copy()
    kind = data.draw(st.sampled_from(["value", "shape", "dtype"]))
    if kind == "value" and a.size:
        flat = a.reshape(-1)
        flat[data.draw(st.integers(0, flat.size - 1))] = data.draw(special)
    elif kind == "shape":
        a = a.reshape(-1)[: data.draw(st.integers(0, max(a.size - 1, 0)))]
    else:
        a = np.array(["x"] * max(a.size, 1))
    arrays[key] = a
    np.savez_compressed(tmp_path / "s.npz", **arrays)
    skill = _expect_clean(dbn.Skill.load, tmp_path / "s.npz")
    if skill is not None:
        for r in skill.relations:
            assert np.all(np.isfinite(r.mean)) and np.all(r.var > 0)
        assert np.all(np.isfinite(skill.time)) and skill.duration > 0


@FUZZ
@given(data=st.data())
def test_corrupted_skill_bytes(skill_file, data, tmp_path):
    """Random byte flips, truncation or garbage in a skill file: a DataError naming it, or a valid skill."""
    blob = bytearray(skill_file.read_bytes())
    how = data.draw(st.sampled_from(["flip", "truncate", "garbage"]))
    if how == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            k = data.draw(st.integers(0, len(blob) - 1))
            blob[k] ^= data.draw(st.integers(1, 255))
    elif how == "truncate":
        blob = blob[: data.draw(st.integers(0, len(blob) - 1))]
    else:
        k = data.draw(st.integers(0, len(blob) - 1))
        blob[k:k + 64] = data.draw(st.binary(min_size=64, max_size=64))
    (tmp_path / "c.skill.npz").write_bytes(bytes(blob))
    try:
        dbn.Skill.load(tmp_path / "c.skill.npz")
    except DbnimitError as exc:
        assert "c.skill.npz" in str(exc)


@FUZZ
@given(data=st.data())
def test_demonstration_arrays(data):
    """Demonstration fields with NaN, wrong shapes, non-increasing time: a DataError, never another error."""
    T = data.draw(st.integers(2, 12))
    t = np.cumsum(data.draw(st.lists(st.floats(-0.1, 2.0), min_size=T, max_size=T)))
    pos = np.array(data.draw(st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32),
                                                min_size=3, max_size=3), min_size=T, max_size=T)))
    grasp = np.array(data.draw(st.lists(st.floats(-1, 2), min_size=T, max_size=T)))
    demo = _expect_clean(dbn.Demonstration, t, effector=dbn.Trajectory(pos), grasp=grasp, name="fuzz")
    if demo is not None:
        assert np.all(np.diff(demo.t) > 0) and np.all(np.isfinite(demo.effector.position))
        task = dbn.Task.load(tasks.path("pick_and_place"))
        try:
            checks.check_demonstrations(task, [demo], ["d.npz"])
        except DbnimitError as exc:
            assert str(exc).startswith("d.npz: ")
            assert np.max(np.abs(pos)) > checks.MAX_POSITION_M or np.median(np.diff(t)) > checks.MAX_TIME_STEP_S


@FUZZ
@given(data=st.data())
def test_plans_before_simulating(data):
    """check_plan: NaN q, decreasing or endless time, wrong joint count are DataErrors naming the file."""
    from types import SimpleNamespace

    L = data.draw(st.integers(0, 8))
    n = data.draw(st.sampled_from([5, 6, 7]))
    t = np.cumsum(data.draw(st.lists(st.floats(-1, 400), min_size=L, max_size=L)))
    q = np.array(data.draw(st.lists(st.lists(st.floats(-4, 4), min_size=n, max_size=n), min_size=L, max_size=L)))
    if L and data.draw(st.booleans()):
        q[data.draw(st.integers(0, L - 1)), 0] = data.draw(special)
    plan = SimpleNamespace(t=t, q=q.reshape(L, n), extras={})
    chain = robots.load("zora")
    try:
        checks.check_plan(plan, "p.npz", chain)
    except DbnimitError as exc:
        assert str(exc).startswith("p.npz: ")
        return
    assert L >= 2 and n == 6 and np.all(np.isfinite(q)) and np.all(np.diff(t) >= 0) and t[-1] - t[0] <= 600


@pytest.fixture(scope="module")
def plan_file(skill_file):
    """A real plan of the skill in the module's scene."""
    out = skill_file.parent / "plan.npz"
    assert main(["reproduce", str(skill_file), "--scene", str(skill_file.parent / "scene.yaml"), "-o", str(out)]) == 0
    return out


@FUZZ
@given(data=st.data())
def test_mutated_plan_files(plan_file, data, tmp_path):
    """Any plan array or metadata field replaced: a DataError naming the file, or a plan check_plan accepts."""
    arrays = dict(np.load(plan_file, allow_pickle=False))
    meta = json.loads(str(arrays["metadata"]))
    if data.draw(st.booleans()):
        key = data.draw(st.sampled_from(sorted(meta)))
        meta = _mutate(meta, (key,), data.draw(values)) if data.draw(st.booleans()) else data.draw(values)
        arrays["metadata"] = np.array(json.dumps(meta, allow_nan=True))
    else:
        key = data.draw(st.sampled_from(sorted(k for k in arrays if k != "metadata")))
        a = arrays[key].astype(float)
        choice = data.draw(st.sampled_from(["value", "scalar", "rows"]))
        if choice == "value" and a.size:
            a = a.copy()
            a.reshape(-1)[data.draw(st.integers(0, a.size - 1))] = data.draw(special)
        elif choice == "scalar":
            a = np.array(data.draw(st.floats(allow_nan=True)))
        else:
            a = a[: data.draw(st.integers(0, max(len(a) - 1, 0)))] if a.ndim else a
        arrays[key] = a
    np.savez_compressed(tmp_path / "p.npz", **arrays)
    from dbnimit.checks import load_plan_checked
    plan = _expect_clean(load_plan_checked, tmp_path / "p.npz", robots.load("zora"))
    if plan is not None:
        assert np.all(np.isfinite(plan.q)) and plan.q.shape == (len(plan.t), 6)


@FEW
@given(data=st.data())
def test_npz_from_other_formats(data, tmp_path):
    """Files that are not NPZ (npy, zip of text, empty, a pickle-needing array): load_npz says so."""
    kind = data.draw(st.sampled_from(["npy", "zip", "empty", "object", "text"]))
    f = tmp_path / "x.npz"
    if kind == "npy":
        buf = io.BytesIO()
        np.save(buf, np.zeros(data.draw(st.integers(0, 5))))
        f.write_bytes(buf.getvalue())
    elif kind == "zip":
        with zipfile.ZipFile(f, "w") as z:
            z.writestr("a.npy", data.draw(st.binary(max_size=40)))
    elif kind == "empty":
        f.write_bytes(b"")
    elif kind == "object":
        np.savez(f, a=np.array([{"x": 1}], dtype=object))
    else:
        f.write_text(data.draw(st.text(max_size=50)))
    with pytest.raises(DbnimitError, match="x.npz"):
        load_npz(f)


# ---------------------------------------------------------------------------------- CLI corpus
def _corpus(root, skill):
    """(argv, exit code, text the one-line message must hold) for bad command lines."""
    (root / "adir").mkdir(exist_ok=True)
    (root / "afile").write_text("x")
    (root / "bin.yaml").write_bytes(b"\x00\x01\x02")
    (root / "dup.yaml").write_text("name: a\nname: b\n")
    (root / "plan.npy.npz").write_bytes(b"\x93NUMPY")
    scene = root / "scene.yaml"
    return [
        (["learn", root / "bin.yaml", root / "adir", "-o", root / "s.npz"], "bin.yaml"),
        (["learn", root / "dup.yaml", root / "adir", "-o", root / "s.npz"], "dup.yaml: name: expected each key once"),
        (["learn", "pick_and_place", root / "nowhere", "-o", root / "s.npz"], "nowhere"),
        (["learn", "pick_and_place", root / "afile", "-o", root / "s.npz"], "afile"),
        (["learn", "pick_and_place", root / "adir", "-o", root / "adir"], "adir: -o"),
        (["learn", "no_such_task", root / "adir", "-o", root / "s.npz"], "no_such_task"),
        (["reproduce", skill, "--scene", root / "bin.yaml", "-o", root / "p.npz"], "bin.yaml"),
        (["reproduce", skill, "--scene", root / "adir", "-o", root / "p.npz"], "adir"),
        (["reproduce", root / "afile", "--scene", scene, "-o", root / "p.npz"], "afile"),
        (["reproduce", skill, "--scene", scene, "-o", root / "afile" / "p.npz"], "afile"),
        (["simulate", root / "plan.npy.npz", "--scene", scene], "plan.npy.npz"),
        (["simulate", skill, "--scene", scene], "metadata"),
        (["simulate", root / "adir", "--scene", scene], "adir"),
        (["simulate", skill, "--scene", scene, "--json", root / "adir"], "--json"),
        (["simulate", skill, "--scene", scene, "--video", root / "v.avi"], "--video"),
        (["plot", skill, "--out", root / "afile"], "--out"),
        (["plot", root / "adir", "--out", root / "plots"], "adir"),
        (["demonstrate", "pouring", "-o", root / "afile"], "-o"),
        (["demonstrate", "pouring", "-o", root / "d", "--demos", "0"], "--demos"),
        (["demonstrate", "pouring", "-o", root / "d", "--demos", "100000000"], "--demos"),
        (["demonstrate", "pouring", "-o", root / "d", "--fps", "5"], "--images"),
        (["demonstrate", "pouring", "-o", root / "d", "--images", "--resolution", "9x9"], "--resolution"),
        (["demonstrate", "pouring", "-o", root / "d", "--images", "--fps", "-3"], "--fps"),
        (["demo", "--out", root / "afile"], "--out"),
        (["demo", "--demos-from", root / "adir", "--demos", "2", "--out", root / "o"], "--demos-from"),
        (["demo", "--demos-from", root / "adir", "--synthetic", "--out", root / "o"], "--demos-from"),
        (["demo", "--synthetic", "--no-render", "--out", root / "o"], "--synthetic"),
        (["demo", "--demos", "-1", "--out", root / "o"], "--demos"),
        (["demo", "--demos-from", root / "adir", "--out", root / "o"], "adir"),
        (["record", root / "nowhere", "--intrinsics", root / "bin.yaml", "--markers", root / "bin.yaml",
          "-o", root / "r"], "nowhere"),
        (["record", root / "adir", "--intrinsics", root / "bin.yaml", "--markers", root / "bin.yaml",
          "-o", root / "afile"], "-o"),
    ]


def test_cli_corpus_one_line_exit_2(skill_file, tmp_path, capsys, monkeypatch):
    """Every command line of the corpus: exit code 2, one line `dbnimit CMD: error: ...` naming the culprit,
    and nothing written (the work never starts)."""
    from dbnimit import demonstrator, pipeline

    for module, name in ((pipeline, "run"), (demonstrator, "demonstrate")):
        monkeypatch.setattr(module, name, lambda *a, **k: (_ for _ in ()).throw(AssertionError("work started")))
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(SCENE))
    for argv, needle in _corpus(tmp_path, skill_file):
        capsys.readouterr()
        code = main([str(a) for a in argv])
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2, (argv, err)
        assert len(lines) == 1 and lines[0].startswith(f"dbnimit {argv[0]}: error: "), (argv, err)
        assert needle in lines[0], (argv, lines[0])
    for name in ("s.npz", "p.npz", "plots", "d", "o", "r"):
        assert not (tmp_path / name).exists(), name


@FEW
@given(argv=st.lists(st.sampled_from(["learn", "reproduce", "simulate", "plot", "demonstrate", "demo", "record",
                                      "-o", "--out", "--scene", "--demos", "--json", "--video", "--seed", "x.npz",
                                      "-1", "nan", "1e9", ".", "pouring", "--overwrite", "--synthetic"]),
                     min_size=1, max_size=6))
def test_random_command_lines_never_crash(argv, tmp_path, capsys, monkeypatch):
    """Random command lines: exit 0-2 (or argparse's usage error), never a traceback or exit 3."""
    from dbnimit import demonstrator, pipeline

    for module, name in ((pipeline, "run"), (demonstrator, "demonstrate")):
        monkeypatch.setattr(module, name, lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code in (0, 1, 2, 130), (argv, err)
    assert "Traceback" not in err

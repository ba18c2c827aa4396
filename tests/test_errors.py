"""Issue 13, one test per class: bad input gives one line and exit code 2 before any work, a failed
task exit 1, a bug exit 3 with a crash log, Ctrl-C 130, and no silently wrong results."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

import dbnimit as dbn
from dbnimit import checks, fileio, tasks
from dbnimit.cli import main
from dbnimit.errors import ConfigError, DataError, PathError, SceneError

SCENE = """task: pick_and_place
objects:
  object: {position: [0.47, -0.17, 0.79]}
  target: {position: [0.47, 0.16, 0.75]}
obstacles:
  - {sphere: {center: [0.56, 0.0, 0.9], radius: 0.045}}
start_q: default
"""


@pytest.fixture(scope="module")
def ws(tmp_path_factory, pick_and_place_files):
    """A folder with 2 demonstrations, a skill, a scene and a plan made by the commands themselves (demonstrate and
    learn once per session: conftest.py)."""
    root = pick_and_place_files(tmp_path_factory.mktemp("badinput"))
    (root / "scene.yaml").write_text(SCENE)
    assert main(["reproduce", str(root / "pp.skill.npz"), "--scene", str(root / "scene.yaml"),
                 "-o", str(root / "plan.npz")]) == 0
    return root


def run_cli(capsys, *argv) -> tuple[int, str]:
    """Exit code and stderr of one in-process CLI call."""
    capsys.readouterr()
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


def one_line(err: str, command: str) -> str:
    """The single error line of ``err`` (asserting there is exactly one, no traceback)."""
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"dbnimit {command}: error: "), lines[0]
    assert "Traceback" not in err
    return lines[0]


def rewrite(src: Path, dst: Path, **changes) -> Path:
    """Copy an NPZ with some arrays replaced."""
    arrays = dict(np.load(src, allow_pickle=False))
    arrays.update(changes)
    np.savez_compressed(dst, **arrays)
    return dst


def forbid(monkeypatch, module, name):
    """Make ``module.name`` fail the test if called (a check must come before that work)."""
    def boom(*a, **k):
        raise AssertionError(f"{name} ran although the input was bad")
    monkeypatch.setattr(module, name, boom)


# ------------------------------------------------------------------------------------- tracebacks
def test_binary_and_latin1_task_files(ws, tmp_path, capsys):
    (tmp_path / "bin.yaml").write_bytes(b"name: x\x00\xff\xfe")
    code, err = run_cli(capsys, "learn", tmp_path / "bin.yaml", ws / "demos", "-o", tmp_path / "s.npz")
    assert code == 2 and "bin.yaml: expected a YAML text file, got binary data" in one_line(err, "learn")
    (tmp_path / "latin.yaml").write_bytes("name: café\nrobot: zora\n".encode("latin-1"))
    code, err = run_cli(capsys, "learn", tmp_path / "latin.yaml", ws / "demos", "-o", tmp_path / "s.npz")
    assert code == 2 and "latin.yaml: expected UTF-8 text, found byte 0xe9" in one_line(err, "learn")
    assert not (tmp_path / "s.npz").exists()


def test_npy_renamed_npz(ws, tmp_path, capsys):
    np.save(tmp_path / "a.npy", np.zeros(3))
    os.replace(tmp_path / "a.npy", tmp_path / "fake.npz")
    code, err = run_cli(capsys, "reproduce", tmp_path / "fake.npz", "--scene", ws / "scene.yaml", "-o", tmp_path / "p.npz")
    assert code == 2 and "fake.npz: not a readable NPZ file" in one_line(err, "reproduce") and "npy" in err
    code, err = run_cli(capsys, "simulate", tmp_path / "fake.npz", "--scene", ws / "scene.yaml")
    assert code == 2 and "fake.npz" in one_line(err, "simulate")
    with pytest.raises(DataError, match="single .npy array"):
        fileio.load_npz(tmp_path / "fake.npz")


def test_nan_in_skill_mean_and_plan_q(ws, tmp_path, capsys, monkeypatch):
    arrays = np.load(ws / "pp.skill.npz")
    mean = arrays["relations/0/mean"].copy()
    mean[5, 1] = np.nan
    bad = rewrite(ws / "pp.skill.npz", tmp_path / "nan.skill.npz", **{"relations/0/mean": mean})
    code, err = run_cli(capsys, "reproduce", bad, "--scene", ws / "scene.yaml", "-o", tmp_path / "p.npz")
    line = one_line(err, "reproduce")
    assert code == 2 and "nan.skill.npz: relations/0/mean: expected finite values" in line and "[5, 1]" in line
    q = np.load(ws / "plan.npz")["q"].copy()
    q[3, 2] = np.nan
    plan = rewrite(ws / "plan.npz", tmp_path / "nan.plan.npz", q=q)
    from dbnimit import execution
    forbid(monkeypatch, execution, "execute")
    code, err = run_cli(capsys, "simulate", plan, "--scene", ws / "scene.yaml")
    assert code == 2 and "nan.plan.npz: q: expected finite joint angles" in one_line(err, "simulate")


def test_corrupted_compressed_skill_data(ws, tmp_path, capsys):
    data = bytearray((ws / "pp.skill.npz").read_bytes())
    with zipfile.ZipFile(ws / "pp.skill.npz") as z:
        info = z.getinfo("relations/0/mean.npy")
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for k in range(start + 4, start + 40):           # inside the deflate stream of one member
        data[k] ^= 0x5A
    (tmp_path / "corrupt.skill.npz").write_bytes(bytes(data))
    code, err = run_cli(capsys, "reproduce", tmp_path / "corrupt.skill.npz", "--scene", ws / "scene.yaml",
                        "-o", tmp_path / "p.npz")
    assert code == 2 and "corrupt.skill.npz: not a readable NPZ file" in one_line(err, "reproduce")
    # an unknown compression method (the ~8 % of random corruptions that raised NotImplementedError)
    data = bytearray((ws / "pp.skill.npz").read_bytes())
    central = data.rfind(info.filename.encode()) - 46        # the member's central-directory entry
    assert data[central:central + 4] == b"PK\x01\x02"
    data[central + 10] = 99
    (tmp_path / "method.skill.npz").write_bytes(bytes(data))
    with pytest.raises(DataError, match="method.skill.npz: not a readable NPZ file"):
        dbn.Skill.load(tmp_path / "method.skill.npz")


def test_output_file_is_a_directory_or_unwritable(ws, tmp_path, capsys, monkeypatch):
    (tmp_path / "adir").mkdir()
    from dbnimit import learning, reproduction
    forbid(monkeypatch, learning, "learn")
    code, err = run_cli(capsys, "learn", "pick_and_place", ws / "demos", "-o", tmp_path / "adir")
    assert code == 2 and "adir: -o: expected a file to write, got an existing directory" in one_line(err, "learn")
    forbid(monkeypatch, reproduction, "reproduce")
    code, err = run_cli(capsys, "reproduce", ws / "pp.skill.npz", "--scene", ws / "scene.yaml", "-o", tmp_path / "adir")
    assert code == 2 and "got an existing directory" in one_line(err, "reproduce")
    (tmp_path / "afile").write_text("x")
    code, err = run_cli(capsys, "reproduce", ws / "pp.skill.npz", "--scene", ws / "scene.yaml",
                        "-o", tmp_path / "afile" / "plan.npz")
    assert code == 2 and "is a file" in one_line(err, "reproduce")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_output_in_read_only_folder(ws, tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, err = run_cli(capsys, "learn", "pick_and_place", ws / "demos", "-o", ro / "s.npz")
        assert code == 2 and "expected a writable place" in one_line(err, "learn")
    finally:
        ro.chmod(0o700)


def test_output_folder_is_an_existing_file(ws, tmp_path, capsys, monkeypatch):
    (tmp_path / "afile").write_text("x")
    code, err = run_cli(capsys, "plot", ws / "pp.skill.npz", "--out", tmp_path / "afile")
    assert code == 2 and "afile: --out: expected a folder, got an existing file" in one_line(err, "plot")
    from dbnimit import demonstrator, pipeline
    forbid(monkeypatch, demonstrator, "demonstrate")
    code, err = run_cli(capsys, "demonstrate", "pick_and_place", "-o", tmp_path / "afile", "--demos", "1")
    assert code == 2 and "expected a folder" in one_line(err, "demonstrate")
    forbid(monkeypatch, pipeline, "run")                  # the demo refused it after 8 s of work
    code, err = run_cli(capsys, "demo", "--out", tmp_path / "afile")
    assert code == 2 and "expected a folder" in one_line(err, "demo")


def test_simulate_checks_outputs_before_simulating(ws, tmp_path, capsys, monkeypatch):
    from dbnimit import execution
    forbid(monkeypatch, execution, "execute")
    (tmp_path / "adir").mkdir()
    code, err = run_cli(capsys, "simulate", ws / "plan.npz", "--scene", ws / "scene.yaml", "--json", tmp_path / "adir")
    assert code == 2 and "--json: expected a file to write, got an existing directory" in one_line(err, "simulate")
    code, err = run_cli(capsys, "simulate", ws / "plan.npz", "--scene", ws / "scene.yaml", "--video", tmp_path / "x.avi")
    assert code == 2 and "--video: expected a path ending in .gif or .mp4" in one_line(err, "simulate")


def test_simulate_gui_without_a_display(ws, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    code, err = run_cli(capsys, "simulate", ws / "plan.npz", "--scene", ws / "scene.yaml", "--gui")
    assert code == 2 and "--gui: expected a display" in one_line(err, "simulate")


def test_simulate_scene_of_another_task(ws, tmp_path, capsys, monkeypatch):
    from dbnimit import execution
    forbid(monkeypatch, execution, "execute")
    pour = SCENE.replace("pick_and_place", "pouring").replace("object:", "bottle:").replace("target:", "glass:")
    (tmp_path / "pour.yaml").write_text(pour)
    code, err = run_cli(capsys, "simulate", ws / "plan.npz", "--scene", tmp_path / "pour.yaml")
    assert code == 2 and "pour.yaml: task: expected 'pick_and_place'" in one_line(err, "simulate")
    code, err = run_cli(capsys, "reproduce", ws / "pp.skill.npz", "--scene", tmp_path / "pour.yaml", "-o", tmp_path / "p.npz")
    assert code == 2 and "pour.yaml: task: expected 'pick_and_place' (the skill's task)" in one_line(err, "reproduce")
    # a pick-and-place scene without the target: named before the simulator builds anything
    (tmp_path / "half.yaml").write_text(SCENE.replace("  target: {position: [0.47, 0.16, 0.75]}\n", ""))
    code, err = run_cli(capsys, "simulate", ws / "plan.npz", "--scene", tmp_path / "half.yaml")
    assert code == 2 and "half.yaml: objects: expected 'target'" in one_line(err, "simulate")


def test_interrupt_is_one_line_exit_130(monkeypatch, capsys, tmp_path):
    import dbnimit.commands.plot as plot

    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(plot, "run", interrupted)
    code, err = run_cli(capsys, "plot", tmp_path / "x.npz")
    assert code == 130 and "interrupted" in err and len(err.strip().splitlines()) == 1


def test_ctrl_c_and_sigterm_in_a_real_run_leave_no_files(tmp_path):
    """A real, long command (40 demonstrations take ~20 s) interrupted after 2 s: one line, 130 / 143, no files."""
    script = Path(sys.executable).parent / "dbnimit"
    exe = [str(script)] if script.exists() else [sys.executable, "-m", "dbnimit.cli"]
    for sig, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
        out = tmp_path / f"demos_{code}"
        # as from a terminal: Ctrl-C's default disposition (a test run started in the background inherits SIGINT
        # ignored, and Python then installs no KeyboardInterrupt handler: the run went on to the end, exit 0)
        proc = subprocess.Popen(exe + ["demonstrate", "pick_and_place", "-o", str(out), "--demos", "40"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        time.sleep(2.0)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == code, err[-500:]
        lines = [ln for ln in err.splitlines() if ln.strip() and "demonstrate pick_and_place:" not in ln]  # progress bar
        assert len(lines) == 1 and "Traceback" not in err, err[-500:]
        assert not out.exists() or not list(out.rglob("*"))
    assert not [p for p in tmp_path.rglob("*.tmp")]


def test_bug_exits_3_with_a_log(monkeypatch, capsys, tmp_path):
    import dbnimit.commands.plot as plot

    def buggy(args):
        return {}["missing"]
    monkeypatch.setattr(plot, "run", buggy)
    monkeypatch.setenv("DBNIMIT_LOG_DIR", str(tmp_path / "logs"))
    code, err = run_cli(capsys, "plot", tmp_path / "x.npz")
    assert code == 3
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "internal error: KeyError" in lines[0] and "Traceback" not in err
    logs = list((tmp_path / "logs").glob("dbnimit-crash-*.log"))
    assert len(logs) == 1 and str(logs[0]) in lines[0]
    assert "Traceback" in logs[0].read_text() and "buggy" in logs[0].read_text()


def test_usage_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["learn"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "dbnimit learn: error:" in err and "--help" in err


# ------------------------------------------------------------------------------ silently wrong
def scene_variant(tmp_path: Path, name: str, old: str, new: str) -> Path:
    assert old in SCENE
    path = tmp_path / f"{name}.yaml"
    path.write_text(SCENE.replace(old, new))
    return path


@pytest.mark.parametrize("name, old, new, message", [
    ("far", "0.47, 0.16, 0.75", "0.47, 0.16, 3.75", "objects.target.position: expected a point within the reach"),
    ("inside", "center: [0.56, 0.0, 0.9], radius: 0.045", "center: [0.47, -0.17, 0.8], radius: 0.08",
     "objects.object.position: expected a point outside every obstacle"),
    ("below", "0.47, -0.17, 0.79", "0.47, -0.17, 0.30", "objects.object.position: expected a point on or above the table"),
    ("over", "center: [0.56, 0.0, 0.9], radius: 0.045", "center: [0.47, -0.17, 0.9], radius: 0.03",
     "obstacles[0]: expected room for 'object' where it stands (the gripper takes it there), got a sphere"),
    ("home", "center: [0.56, 0.0, 0.9], radius: 0.045", "center: [0.42, 0.0, 1.2], radius: 0.05",
     "obstacles[0]: expected the robot's start configuration clear of it, got a sphere"),
    ("start", "start_q: default", "start_q: [100, 0, 0, 0, 0, 0]", "start_q[0]: expected an angle inside zora's joint range"),
    ("joints", "start_q: default", "start_q: [0, 0, 0]", "start_q: expected 6 joint angles"),
    ("flat", "center: [0.56, 0.0, 0.9]", "center: [0.56, 0.0]", "obstacles[0].sphere.center: expected [x, y, z]"),
])
def test_scene_checked_against_skill_and_robot(ws, tmp_path, capsys, monkeypatch, name, old, new, message):
    from dbnimit import reproduction
    forbid(monkeypatch, reproduction, "reproduce")
    scene = scene_variant(tmp_path, name, old, new)
    code, err = run_cli(capsys, "reproduce", ws / "pp.skill.npz", "--scene", scene, "-o", tmp_path / "p.npz")
    assert code == 2 and f"{name}.yaml: {message}" in one_line(err, "reproduce")


def test_good_scenes_pass_the_checks(ws):
    """Every sampled context of the three tasks (with and without obstacles, the patch) passes check_scene."""
    from dbnimit.execution import default_context, sample_contexts
    from dbnimit.execution.contexts import with_patch
    from dbnimit.bench._scenes import column_obstacles, fitted_u_shape

    skill = dbn.Skill.load(ws / "pp.skill.npz")
    for ctx in [default_context("pick_and_place"), *sample_contexts("pick_and_place", 5, seed=1)]:
        checks.check_scene(skill, ctx, "default", "scene.yaml")
        obstacles = column_obstacles(pick=ctx.position("object"), place=ctx.position("target") + [0, 0, 0.04])
        checks.check_scene(skill, ctx.with_obstacles(obstacles, "column"), "home", "scene.yaml")
        # the task file's U (transport 15 cm over the box's centre): at 20 cm over the marker the upper plate
        # holds Zora's home wrist 3 cm deep, which the room check refuses
        u_shape = fitted_u_shape(ctx.position("object"), ctx.position("target") + [0, 0, 0.04], 0.15)
        checks.check_scene(skill, ctx.with_obstacles(list(u_shape), "u"), "home", "scene.yaml")
    whiteboard = with_patch(default_context("whiteboard"))
    checks._check_not_inside_obstacles(whiteboard, "wb.yaml")


def test_demonstrations_in_millimetres_or_milliseconds(ws, tmp_path, capsys, monkeypatch):
    demos = dbn.load_demonstrations(ws / "demos")

    def scaled(d, ps, ts):
        tr = lambda t: dbn.Trajectory(t.position * ps, t.orientation)  # noqa: E731
        return dbn.Demonstration(d.t * ts, effector=tr(d.effector), objects={k: tr(v) for k, v in d.objects.items()},
                                 joints=d.joints, grasp=d.grasp, name=d.name, metadata=dict(d.metadata))
    from dbnimit import learning
    forbid(monkeypatch, learning, "learn")
    for folder, ps, ts, message in (("mm", 1000.0, 1.0, "effector.position: expected metres"),
                                    ("ms", 1.0, 1000.0, "t: expected seconds")):
        dbn.save_demonstrations(tmp_path / folder, [scaled(d, ps, ts) for d in demos])
        code, err = run_cli(capsys, "learn", "pick_and_place", tmp_path / folder, "-o", tmp_path / "s.npz")
        line = one_line(err, "learn")
        assert code == 2 and message in line and ("millimetres" in line if folder == "mm" else "milliseconds" in line)


def test_overlong_demonstrations_are_refused_before_alignment():
    T = checks.MAX_ALIGNED_SAMPLES + 1
    demo = dbn.Demonstration(np.arange(T) * 0.001, effector=dbn.Trajectory(np.zeros((T, 3))), name="long")
    task = dbn.Task.load(tasks.path("pick_and_place"))
    with pytest.raises(DataError, match=f"long.npz: t: expected at most {T - 1} samples"):
        checks.check_demonstrations(task, [demo], ["long.npz"])
    checks.check_demonstrations(task, [demo.resample(np.linspace(0, demo.t[-1], 500))], ["short.npz"])


def test_negative_variance_in_a_skill(ws, tmp_path):
    var = np.load(ws / "pp.skill.npz")["relations/1/var"].copy()
    var[7, 0] = -1e-4
    bad = rewrite(ws / "pp.skill.npz", tmp_path / "neg.skill.npz", **{"relations/1/var": var})
    with pytest.raises(DataError, match=r"neg.skill.npz: relations/1/var: expected variances > 0.*\[7, 0\]"):
        dbn.Skill.load(bad)


def test_duplicate_yaml_key_and_yaml12_floats(tmp_path):
    text = tasks.path("pick_and_place").read_text(encoding="utf-8")
    (tmp_path / "dup.yaml").write_text(text + "kernel:\n  bandwidth: 0.1\n")
    with pytest.raises(ConfigError, match=r"dup.yaml: kernel: expected each key once, found it on line \d+ and again"):
        dbn.Task.load(tmp_path / "dup.yaml")
    (tmp_path / "f.yaml").write_text(text.replace("position: 1.0e-6", "position: 1e-6").replace("bandwidth: 0.02",
                                                                                                 "bandwidth: 2E-2"))
    task = dbn.Task.load(tmp_path / "f.yaml")
    assert task.kernel.variance_floor.position == 1e-6 and task.kernel.bandwidth == 0.02
    assert fileio.parse_yaml("a: 1e3\nb: on\nc: 1e3x\n") == {"a": 1000.0, "b": True, "c": "1e3x"}


@pytest.mark.parametrize("old, new, key", [
    ("sigma: 0.005", "sigma: 1e-300", "reproduction.obstacles.sigma"),
    ("margin: 0.04", "margin: 40", "reproduction.obstacles.margin"),
    ("position: 1.0e-6", "position: 1e-300", "kernel.variance_floor.position"),
])
def test_settings_that_overflow_the_inference_are_refused(tmp_path, old, new, key):
    text = tasks.path("pick_and_place").read_text(encoding="utf-8")
    assert old in text
    (tmp_path / "t.yaml").write_text(text.replace(old, new))
    with pytest.raises(ConfigError, match=f"t.yaml: {key}: expected a number in"):
        dbn.Task.load(tmp_path / "t.yaml")


def test_demos_from_beside_demos_or_synthetic(ws, capsys, monkeypatch, tmp_path):
    from dbnimit import pipeline
    forbid(monkeypatch, pipeline, "run")
    for extra in (["--demos", "3"], ["--synthetic"], ["--seed", "2"]):
        code, err = run_cli(capsys, "demo", "--demos-from", ws / "demos", "--out", tmp_path / "d", *extra)
        assert code == 2 and f"--demos-from: expected no {extra[0]} beside it" in one_line(err, "demo")


def test_stale_demonstrations_refused_or_reported(ws, tmp_path, capsys, monkeypatch):
    folder = tmp_path / "demos"
    assert main(["demonstrate", "pick_and_place", "-o", str(folder), "--demos", "3", "--seed", "1"]) == 0
    code, err = run_cli(capsys, "demonstrate", "pick_and_place", "-o", folder, "--demos", "2")
    assert code == 2 and "expected a new folder or one without earlier results, found 4" in one_line(err, "demonstrate")
    assert main(["demonstrate", "pick_and_place", "-o", str(folder), "--demos", "2", "--overwrite"]) == 0
    assert len(dbn.load_demonstrations(folder)) == 2          # the older three are gone
    # a file copied in by hand is reported by learn
    (folder / "old_one.npz").write_bytes((ws / "demos" / "pick_and_place_00.npz").read_bytes())
    assert [p.name for p in checks.stale_demonstrations(folder)] == ["old_one.npz"]
    code, err = run_cli(capsys, "learn", "pick_and_place", folder, "-o", tmp_path / "s.npz")
    assert code == 0 and "warning" in err and "old_one.npz" in err and "1 of 3" in err


def test_demo_out_folder_reuse_needs_overwrite(tmp_path, capsys, monkeypatch):
    from dbnimit.commands.demo import DEMO_RESULTS
    out = tmp_path / "out"
    (out / "constraints").mkdir(parents=True)
    for name in ("pick_and_place.skill.npz", "summary.json", "constraints/relation_a.png", "notes.txt"):
        (out / name).write_text("old")
    from dbnimit import pipeline
    forbid(monkeypatch, pipeline, "run")
    code, err = run_cli(capsys, "demo", "pouring", "--out", out)
    assert code == 2 and "pass --overwrite" in one_line(err, "demo")
    removed = fileio.remove_results(out, DEMO_RESULTS)
    assert len(removed) == 3 and sorted(p.name for p in out.rglob("*") if p.is_file()) == ["notes.txt"]


def test_demo_exits_1_when_the_task_failed(tmp_path, capsys, monkeypatch):
    from types import SimpleNamespace

    from dbnimit import pipeline
    monkeypatch.setattr(pipeline, "run", lambda *a, **k: SimpleNamespace())
    monkeypatch.setattr(pipeline, "write_outputs", lambda result, out: {})
    summary = {"task": "pick_and_place", "method": "batch", "success": False, "stages": {}, "seconds_total": 1.0,
               "demonstrations": {"count": 1, "source": "test"}, "metrics": {},
               "perception": {"position_error_mm_median": None}}
    monkeypatch.setattr(pipeline, "summary", lambda result: summary)
    capsys.readouterr()
    assert main(["demo", "--out", str(tmp_path / "o"), "--quiet"]) == 1
    assert "FAILED" in capsys.readouterr().out
    summary["success"] = True
    assert main(["demo", "--out", str(tmp_path / "o2"), "--quiet"]) == 0


# ------------------------------------------------------------------------------------------- hangs
def test_plan_timed_in_ms_and_huge_steps(ws, tmp_path, capsys, monkeypatch):
    t = np.load(ws / "plan.npz")["t"] * 1000.0
    plan = rewrite(ws / "plan.npz", tmp_path / "ms.plan.npz", t=t)
    from dbnimit import execution
    forbid(monkeypatch, execution, "execute")
    code, err = run_cli(capsys, "simulate", plan, "--scene", ws / "scene.yaml")
    assert code == 2 and "t: expected a plan of at most 600 s" in one_line(err, "simulate") and "milliseconds" in err
    text = tasks.path("pick_and_place").read_text(encoding="utf-8")
    (tmp_path / "big.yaml").write_text(text.replace("steps: 100", "steps: 100000000"))
    with pytest.raises(ConfigError, match=r"reproduction.steps: expected an integer >= 2 and <= 5000"):
        dbn.Task.load(tmp_path / "big.yaml")
    arrays = dict(np.load(ws / "pp.skill.npz"))
    meta = json.loads(str(arrays["metadata"]))
    meta["duration"] *= 1000.0
    rewrite(ws / "pp.skill.npz", tmp_path / "ms.skill.npz", metadata=np.array(json.dumps(meta)))
    with pytest.raises(DataError, match="duration: expected at most 3600 s.*milliseconds"):
        dbn.Skill.load(tmp_path / "ms.skill.npz")


# ------------------------------------------------------------------------------------ output hygiene
def test_kill_leaves_no_visible_temporary(tmp_path):
    code = ("import sys, time\nfrom dbnimit.fileio import atomic_write\n"
            "def slow(f):\n    f.write(b'x' * 1000); f.flush(); print('writing', flush=True); time.sleep(60)\n"
            "atomic_write(sys.argv[1], slow)\n")
    for sig in (signal.SIGKILL, signal.SIGTERM):
        proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "out.bin")], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "writing"
        proc.send_signal(sig)
        proc.wait(timeout=30)
        assert list(tmp_path.iterdir()) == []


def test_sigterm_removes_the_named_temporary(tmp_path):
    """Without unnamed files, the CLI's SIGTERM handler still removes the temporary (exit 143)."""
    code = ("import signal, sys, time\nfrom dbnimit import cli, fileio\n"
            "fileio._open_unnamed = lambda folder: None\n"
            "signal.signal(signal.SIGTERM, cli._on_sigterm)\n"
            "def slow(f):\n    f.write(b'x' * 1000); f.flush(); print('writing', flush=True); time.sleep(60)\n"
            "try:\n    fileio.atomic_write(sys.argv[1], slow)\nexcept cli.Terminated:\n    sys.exit(143)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "out.bin")], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    assert [p.name for p in tmp_path.iterdir()][0].endswith(".tmp")     # the named temporary exists meanwhile
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 143
    assert list(tmp_path.iterdir()) == []


def test_unnamed_file_without_proc_link_still_lands(tmp_path, monkeypatch):
    def no_link(fd, name):
        raise OSError(18, "Invalid cross-device link")
    monkeypatch.setattr(fileio, "_link_unnamed", no_link)
    path = fileio.atomic_write_bytes(tmp_path / "a.bin", b"abc" * 100000)
    assert path.read_bytes() == b"abc" * 100000 and [p.name for p in tmp_path.iterdir()] == ["a.bin"]


def test_named_temporaries_are_swept_at_the_next_start(tmp_path, monkeypatch):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    stale = tmp_path / f".plan.npz.{pid}.abcd1234.tmp"
    stale.write_bytes(b"half")
    alive = tmp_path / f".plan.npz.{os.getpid()}.abcd1234.tmp"
    alive.write_bytes(b"being written")
    monkeypatch.setattr(fileio, "_open_unnamed", lambda folder: None)     # the named-temporary fallback
    fileio.atomic_write_bytes(tmp_path / "plan.npz", b"new")
    assert not stale.exists() and alive.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([alive.name, "plan.npz"])


@pytest.mark.parametrize("unnamed", [True, False])
def test_modes_follow_the_umask(tmp_path, monkeypatch, unnamed):
    if not unnamed:
        monkeypatch.setattr(fileio, "_open_unnamed", lambda folder: None)
    old = os.umask(0o022)
    try:
        assert (fileio.atomic_write_bytes(tmp_path / "a", b"1").stat().st_mode & 0o777) == 0o644
        os.umask(0o077)
        assert (fileio.atomic_write_bytes(tmp_path / "b", b"1").stat().st_mode & 0o777) == 0o600
        os.umask(0o002)
        assert (fileio.atomic_write_bytes(tmp_path / "c", b"1").stat().st_mode & 0o777) == 0o664
    finally:
        os.umask(old)


def test_path_checks_directly(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(PathError, match="got an existing directory"):
        fileio.check_output_file(tmp_path, "-o")
    with pytest.raises(PathError, match="is a file"):
        fileio.check_output_file(tmp_path / "f" / "deeper" / "x.npz", "-o")
    assert fileio.check_output_file(tmp_path / "new" / "deeper" / "x.npz", "-o").name == "x.npz"
    assert not (tmp_path / "new").exists()                 # checking creates nothing
    with pytest.raises(PathError, match="expected a folder, got an existing file"):
        fileio.check_output_dir(tmp_path / "f", "--out", ("*.png",))


def test_scene_error_classes():
    assert issubclass(PathError, dbn.DbnimitError) and issubclass(SceneError, dbn.DbnimitError)

"""docs/tutorial.md's own task (a cup on its saucer), run from the page's files through the command line (in this
process: conftest.py's ``run_cli``) at reduced size (4 demonstrations): demonstrate (keyframes) -> learn -> reproduce
-> simulate succeeds; a scene that does not fit the task is exit code 2 (bad input), not 1 (the task failed)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"


def _files(folder: Path) -> None:
    text = DOC.read_text()
    for name in ("stack_cup.yaml", "scene.yaml"):
        block = re.search(rf"```yaml file={re.escape(name)}\n(.*?)```", text, re.S)
        assert block, f"docs/tutorial.md has no ```yaml file={name} block"
        (folder / name).write_text(block.group(1))


@pytest.mark.slow
def test_tutorial_cup_on_saucer_end_to_end(tmp_path, run_cli):
    _files(tmp_path)

    def _cli(folder: Path, *args: str):
        return run_cli(*args, cwd=folder)          # the command line in this process, in the page's folder

    steps = [("demonstrate", "stack_cup.yaml", "-o", "demos", "--demos", "4"),
             ("learn", "stack_cup.yaml", "demos", "-o", "cup.skill.npz"),
             ("reproduce", "cup.skill.npz", "--scene", "scene.yaml", "-o", "plan.npz"),
             ("simulate", "plan.npz", "--scene", "scene.yaml", "--json", "outcome.json")]
    for step in steps:
        proc = _cli(tmp_path, *step)
        assert proc.returncode == 0, (step, proc.stdout, proc.stderr)
    assert "stack_cup SUCCESS" in proc.stdout
    import json

    outcome = json.loads((tmp_path / "outcome.json").read_text())
    assert outcome["success"] and outcome["metrics"]["grasped"] and outcome["metrics"]["cup_error_m"] < 0.02
    # a scene without the saucer and one with an object the task does not have: bad input, exit code 2
    (tmp_path / "missing.yaml").write_text("task: stack_cup.yaml\nobjects:\n  cup: {position: [0.45, -0.18]}\n")
    (tmp_path / "unknown.yaml").write_text("task: stack_cup.yaml\nobjects:\n  cup: {position: [0.45, -0.18]}\n"
                                           "  saucer: {position: [0.48, 0.15]}\n  teapot: {position: [0.5, 0.0]}\n")
    for scene, message in (("missing.yaml", "missing.yaml: objects: expected 'saucer'"),
                           ("unknown.yaml", "unknown.yaml: objects.teapot: task 'stack_cup' has no object 'teapot'")):
        for command in (("reproduce", "cup.skill.npz", "--scene", scene, "-o", "p2.npz"),
                        ("simulate", "plan.npz", "--scene", scene)):
            proc = _cli(tmp_path, *command)
            assert proc.returncode == 2 and message in proc.stderr, (command, proc.stderr)
    # the plan's task and the scene's differ: exit code 2 as well
    (tmp_path / "pick.yaml").write_text("task: pick_and_place\nobjects:\n  object: {position: [0.45, -0.18]}\n"
                                        "  target: {position: [0.47, 0.16]}\n")
    proc = _cli(tmp_path, "simulate", "plan.npz", "--scene", "pick.yaml")
    assert proc.returncode == 2 and "expected 'stack_cup'" in proc.stderr

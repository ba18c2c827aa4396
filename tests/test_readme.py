"""The README's Python snippet runs as printed, from any folder and from the repository root."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _snippet() -> str:
    (code,) = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    return code


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    from dbnimit.cli import main

    folder = tmp_path_factory.mktemp("readme") / "demos"
    # the files the snippet reads, written in this process (the snippet itself runs in a fresh interpreter)
    assert main(["demonstrate", "pick_and_place", "-o", str(folder), "--demos", "4"]) == 0
    return folder


def _run(code: str, cwd: Path, python: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([python, "-c", code], cwd=cwd, capture_output=True, text=True, env=env, timeout=600)


@pytest.mark.slow
def test_snippet_from_another_folder(demos):
    out = _run(_snippet(), demos.parent, sys.executable)
    assert out.returncode == 0, out.stderr[-1500:]
    assert re.fullmatch(r"100 slices, NLL [0-9.]+, constraints met: True\n", out.stdout), out.stdout


@pytest.mark.slow
def test_snippet_from_the_repository_root_uses_the_source_tree(demos):
    """In the root, ``import dbnimit`` is the source folder (the current folder comes first on sys.path);
    dbnimit.factors / .tasks / .bench live beside it and must still import. The interpreter runs without
    the installed dbnimit's path hooks (site-packages only on PYTHONPATH, so no .pth file is processed)."""
    code = _snippet().replace('"demos/"', repr(str(demos)))
    code += ("\nimport dbnimit.factors, dbnimit.bench\n"
             f"assert dbnimit.__file__ == {str(ROOT / 'dbnimit' / '__init__.py')!r}, dbnimit.__file__\n"
             f"assert dbnimit.factors.__file__ == {str(ROOT / 'factors' / '__init__.py')!r}\n")
    env = {**os.environ, "PYTHONPATH": sysconfig.get_paths()["purelib"] + os.pathsep + sysconfig.get_paths()["platlib"]}
    python = getattr(sys, "_base_executable", sys.executable)
    out = _run(code, ROOT, python, env)
    assert out.returncode == 0, out.stderr[-1500:]
    assert "slices, NLL" in out.stdout

"""The installed package: CLI entry point, sub-package list, and a built wheel's contents."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _declared_packages() -> tuple[list[str], dict[str, str]]:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    return meta["packages"], meta["package-dir"]


def _source_packages() -> set[str]:
    """Every folder with an __init__.py, named as it is installed."""
    _, mapping = _declared_packages()
    names = set()
    for installed, folder in mapping.items():
        base = ROOT / folder
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base).parts
            names.add(".".join((installed, *rel)))
    return names


def test_every_source_package_is_declared():
    declared, _ = _declared_packages()
    missing = _source_packages() - set(declared)
    assert not missing, f"add these to [tool.setuptools] packages in pyproject.toml: {sorted(missing)}"


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """Run the installed console script (outside the source tree, so the installed package is used)."""
    script = Path(sys.executable).parent / "dbnimit"
    return subprocess.run([str(script), *args], capture_output=True, text=True, cwd=cwd)


def test_cli_help_lists_commands(tmp_path):
    out = _cli("--help", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "demo" in out.stdout and "bench" in out.stdout


def _module_names(folder: Path) -> list[str]:
    """The ``NAME`` of every public module in ``folder``, read from the source (not imported)."""
    import ast

    names = []
    for path in sorted(folder.glob("[!_]*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == ["NAME"]:
                names.append(node.value.value)
    return names


_HELP_OF_EVERY_COMMAND = """
import contextlib, io, json
from dbnimit import cli

def helps(prefix):
    out = {}
    parser = cli.build_parser()
    for word in prefix:
        parser = parser._subparsers._group_actions[0].choices[word]
    for name in parser._subparsers._group_actions[0].choices:
        text, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(text), contextlib.redirect_stderr(err):
            try:
                code = cli.main([*prefix, name, "--help"])
            except SystemExit as exc:
                code = exc.code
        out[" ".join([*prefix, name])] = [code, text.getvalue(), err.getvalue()]
    return out

print(json.dumps({**helps([]), **helps(["bench"])}))
"""


def test_cli_help_of_every_command_and_benchmark(tmp_path):
    """``dbnimit CMD --help`` and ``dbnimit bench NAME --help`` of every command and benchmark, through the CLI's
    error boundary (``cli.main``), in one fresh interpreter outside the source tree (one process per command cost
    ~1 s each, the imports; ``test_cli_help_lists_commands`` runs the console script itself)."""
    import json

    run = subprocess.run([sys.executable, "-c", _HELP_OF_EVERY_COMMAND], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    helps = json.loads(run.stdout)
    expected = _module_names(ROOT / "dbnimit" / "commands") + [f"bench {n}" for n in _module_names(ROOT / "bench")]
    assert sorted(helps) == sorted(expected)
    for name, (code, out, err) in helps.items():
        assert code == 0, f"dbnimit {name} --help: exit {code}: {err}"
        assert out.startswith(f"usage: dbnimit {name}"), f"dbnimit {name} --help: {out[:200]!r}"


@pytest.mark.slow
def test_built_wheel_contains_packages_and_task_files(tmp_path):
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-w", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = tmp_path.glob("dbnimit-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert not any(n.startswith(("factors/", "bench/", "tasks/")) for n in names), "no top-level clash packages"
    assert "dbnimit/factors/__init__.py" in names
    assert "dbnimit/bench/__init__.py" in names
    for task in (ROOT / "tasks").glob("*.yaml"):
        assert f"dbnimit/tasks/{task.name}" in names
    for data in (ROOT / "dbnimit" / "robots" / "data").glob("*.*"):
        assert f"dbnimit/robots/data/{data.name}" in names
    # the wheel imports on its own (outside the source tree) and finds its task files
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--target", str(target), str(wheel)],
                   check=True, capture_output=True)
    code = (
        "import dbnimit, dbnimit.factors, dbnimit.tasks as t, dbnimit.bench;"
        "assert dbnimit.__file__.startswith(%r), dbnimit.__file__;"
        "print(','.join(t.available()))" % str(target)
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr
    found = [name for name in run.stdout.strip().split(",") if name]
    assert found == sorted(p.stem for p in (ROOT / "tasks").glob("*.yaml"))


def test_public_names_stay_functions_and_classes_after_importing_every_module():
    """A sub-module named like a public name would shadow it once imported (dbnimit.reproduce did)."""
    import importlib
    import pkgutil
    import types

    import dbnimit

    for info in pkgutil.walk_packages(dbnimit.__path__, "dbnimit."):
        if ".commands." not in info.name and ".bench." not in info.name:
            importlib.import_module(info.name)
    for name in dbnimit._LAZY:
        assert not isinstance(getattr(dbnimit, name), types.ModuleType), f"dbnimit.{name} is shadowed by a module"

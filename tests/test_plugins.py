"""Plug-ins from outside the package (dbnimit.plugins): factor types, predicates and robot profiles from
entry points of an installed distribution and from plug-in folders; the example plug-in package installed
by pip into a temporary folder."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dbnimit import factors, plugins, predicates, robots
from dbnimit.errors import ConfigError, RobotModelError
from dbnimit.robots.profile import load_profile

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "dbnimit" / "robots" / "data"
PLANE_SIDE = ROOT / "examples" / "plane_side"

FACTOR = '''
"""A test plug-in factor: pull the effector towards a point (a plain slice term)."""
from dbnimit.factors import SliceTerm

NAME = "{name}"
DESCRIPTION = "test plug-in"


def build(problem):
    return []
'''

PREDICATE = '''
"""A test plug-in predicate: always true, with one metric."""
from dbnimit.predicates import Verdict

NAME = "{name}"
DESCRIPTION = "test plug-in"


def parse(source, value, key, names, bodies):
    return dict(value or {{}})


def measure(ex, p):
    return Verdict(True, {{"answer": 42.0}}, [])
'''


@pytest.fixture
def clean(monkeypatch):
    """No plug-in folders or entry points of an earlier test; caches forgotten before and after."""
    monkeypatch.delenv(plugins.ENV_VAR, raising=False)
    monkeypatch.setattr(plugins, "_added", [])
    plugins.refresh()
    load_profile.cache_clear()
    yield
    plugins.refresh()
    load_profile.cache_clear()


def _plugin_folder(root: Path) -> Path:
    (root / "factors").mkdir(parents=True)
    (root / "predicates").mkdir()
    (root / "robots").mkdir()
    (root / "factors" / "folder_factor.py").write_text(FACTOR.format(name="folder_factor"))
    (root / "factors" / "_private.py").write_text("raise RuntimeError('never imported')\n")
    (root / "predicates" / "folder_predicate.py").write_text(PREDICATE.format(name="folder_predicate"))
    text = (DATA / "zora.yaml").read_text().replace("name: zora", "name: my_zora").replace(
        "urdf: {data: zora.urdf}", "urdf: {file: zora.urdf}")
    (root / "robots" / "my_zora.yaml").write_text(text)
    shutil.copy(DATA / "zora.urdf", root / "robots" / "zora.urdf")
    shutil.copy(DATA / "zora_spheres.csv", root / "robots" / "zora_spheres.csv")
    return root


def test_folder_from_the_environment_adds_all_three_kinds(clean, tmp_path, monkeypatch):
    folder = _plugin_folder(tmp_path / "mine")
    assert "folder_factor" not in factors.available()
    monkeypatch.setenv(plugins.ENV_VAR, str(folder))
    plugins.refresh()
    assert "folder_factor" in factors.available() and "_private" not in factors.available()
    assert factors.get("folder_factor").build(None) == []
    assert "folder_predicate" in predicates.available()
    assert predicates.get("folder_predicate").measure(None, {}).metrics == {"answer": 42.0}
    assert "my_zora" in robots.profile_names() and "my_zora" in robots.robot_names()
    mine, zora = robots.load("my_zora"), robots.load("zora")
    assert mine.joint_names == zora.joint_names
    q = np.array([0.1, 0.5, -0.2, 1.0, 0.3, -0.4])
    np.testing.assert_allclose(mine.fk(q), zora.fk(q), atol=1e-12)
    assert len(mine.collision_spheres.radii) == len(zora.collision_spheres.radii) > 0   # the spheres beside the profile


def test_add_folder_relative_to_the_file_that_names_it(clean, tmp_path):
    _plugin_folder(tmp_path / "plugins")
    task_file = tmp_path / "task.yaml"
    plugins.add_folder("plugins", source=str(task_file))
    assert "folder_factor" in factors.available()
    with pytest.raises(ConfigError, match=r"task\.yaml: plugins: expected a folder"):
        plugins.add_folder("missing", source=str(task_file))


def test_shipped_names_win_and_unknown_names_are_listed(clean, tmp_path, monkeypatch):
    folder = tmp_path / "p"
    (folder / "factors").mkdir(parents=True)
    (folder / "factors" / "motion.py").write_text("raise RuntimeError('the shipped motion is used')\n")
    monkeypatch.setenv(plugins.ENV_VAR, str(folder))
    plugins.refresh()
    assert factors.get("motion").__name__ == "dbnimit.factors.motion"
    with pytest.raises(ConfigError, match="unknown factor type 'nope'"):
        factors.get("nope")
    with pytest.raises(RobotModelError, match="unknown robot profile 'nope'"):
        load_profile("nope")


def test_a_plugin_whose_name_differs_from_its_file_is_refused(clean, tmp_path, monkeypatch):
    folder = tmp_path / "p"
    (folder / "factors").mkdir(parents=True)
    (folder / "factors" / "alpha.py").write_text(FACTOR.format(name="beta"))
    monkeypatch.setenv(plugins.ENV_VAR, str(folder))
    plugins.refresh()
    with pytest.raises(ConfigError, match=r"NAME = 'beta'; expected 'alpha'"):
        factors.get("alpha")


def _write_distribution(site: Path, entry_points: str, modules: dict[str, str]) -> None:
    """A distribution as pip leaves it: modules, and a dist-info with METADATA and entry_points.txt."""
    info = site / "dbnimit_test_plugins-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: dbnimit-test-plugins\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(entry_points))
    for name, text in modules.items():
        (site / f"{name}.py").write_text(text)


def test_entry_points_of_an_installed_distribution(clean, tmp_path, monkeypatch):
    site = tmp_path / "site"
    profile = tmp_path / "arm" / "ep_zora.yaml"
    profile.parent.mkdir()
    profile.write_text((DATA / "zora.yaml").read_text().replace("name: zora", "name: ep_zora").replace(
        "spheres: zora_spheres.csv", ""))
    _write_distribution(site, """
        [dbnimit.factors]
        ep_factor = dbnimit_test_factor
        [dbnimit.predicates]
        ep_predicate = dbnimit_test_predicate
        [dbnimit.robots]
        ep_zora = dbnimit_test_robot:PROFILE
        broken = dbnimit_test_missing
        """, {"dbnimit_test_factor": FACTOR.format(name="ep_factor"),
              "dbnimit_test_predicate": PREDICATE.format(name="ep_predicate"),
              "dbnimit_test_robot": f"PROFILE = {str(profile)!r}\n"})
    monkeypatch.syspath_prepend(str(site))
    plugins.refresh()
    assert plugins.names("factors") == ["ep_factor"]
    assert factors.get("ep_factor").DESCRIPTION == "test plug-in"
    assert "ep_predicate" in predicates.available()
    assert load_profile("ep_zora").name == "ep_zora"
    assert len(robots.load("ep_zora").joint_names) == 6
    with pytest.raises(ConfigError, match="entry point 'dbnimit_test_missing' does not load"):
        plugins.load("robots", "broken")


@pytest.mark.slow
def test_example_plugin_package_installs_with_pip_and_registers_plane_side(tmp_path):
    target = tmp_path / "site"
    install = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
                              "--no-index", "--target", str(target), str(PLANE_SIDE)],
                             capture_output=True, text=True)
    assert install.returncode == 0, install.stderr[-2000:]
    assert list(target.glob("dbnimit_plane_side-*.dist-info/entry_points.txt"))
    code = ("import dbnimit.factors as f; m = f.get('plane_side');"
            "assert m.__file__.startswith(%r), m.__file__;"
            "p = m.Params(normal=(0.0, -1.0), offset=1.0, sigma=0.05);"
            "print(','.join(f.available()), m.NAME, p.sigma)" % str(target))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr[-2000:]
    names, name, sigma = run.stdout.split()
    assert "plane_side" in names.split(",") and "motion" in names.split(",")
    assert (name, float(sigma)) == ("plane_side", 0.05)


def test_a_task_file_names_its_plugin_folders(clean, tmp_path):
    import yaml

    from dbnimit.task import Task

    (tmp_path / "mine" / "factors").mkdir(parents=True)
    (tmp_path / "mine" / "factors" / "task_factor.py").write_text(FACTOR.format(name="task_factor"))
    doc = {"name": "reach", "robot": "point", "dim": 3, "objects": ["target"],
           "relations": [{"object": "target", "frame": "object"}],
           "reproduction": {"factors": ["task_factor"]}, "plugins": "mine"}
    task_file = tmp_path / "task.yaml"
    task_file.write_text(yaml.safe_dump(doc))
    assert "task_factor" not in factors.available()
    task = Task.load(task_file)
    assert "task_factor" in factors.available()
    assert task.reproduction.factors == ("task_factor",)
    assert task.plugins == (str((tmp_path / "mine").resolve()),)
    assert Task.from_dict(task.to_dict()).plugins == task.plugins     # skill files keep the resolved folder
    task_file.write_text(yaml.safe_dump({**doc, "plugins": ["mine", "gone"]}))
    with pytest.raises(ConfigError, match=r"task\.yaml: plugins\[1\]: expected a folder .*'gone'"):
        Task.load(task_file)
    task_file.write_text(yaml.safe_dump({**doc, "plugins": 3}))
    with pytest.raises(ConfigError, match=r"task\.yaml: plugins: expected a folder or a non-empty list"):
        Task.load(task_file)

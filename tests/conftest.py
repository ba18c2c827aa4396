"""Shared fixtures: the real pbdlib files shipped in tests/data, installed as ``dbnimit data fetch`` does; a PyBullet
client and a profiled robot loaded in it (the robot-profile and collision-sphere tests); the command line run in
this process (``run_cli``); two pick-and-place demonstrations and their skill made once by the commands
(``pick_and_place_files``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import shutil

import numpy as np
import pytest

PBDLIB_FIXTURE = Path(__file__).parent / "data" / "pbdlib"


@pytest.fixture(scope="session")
def pbdlib_data(tmp_path_factory) -> Path:
    """The converted pbdlib folder (reach_target and letters A, G) from the upstream files in tests/data."""
    from dbnimit.datasets import pbdlib_source

    return pbdlib_source.fetch(tmp_path_factory.mktemp("cache"), letters="AG", source=PBDLIB_FIXTURE, progress=False)


class ProfiledBody:
    """A profiled robot's chain and its URDF in a PyBullet client."""

    def __init__(self, cid: int, name: str):
        import pybullet as p

        import dbnimit.robots as robots
        from dbnimit.robots.profile import load_profile

        self.cid, self.chain, self.profile = cid, robots.load(name), load_profile(name)
        self.body = p.loadURDF(str(self.chain.urdf_path), useFixedBase=True, physicsClientId=cid)
        infos = [p.getJointInfo(self.body, j, physicsClientId=cid) for j in range(p.getNumJoints(self.body, physicsClientId=cid))]
        self.link_index = {i[12].decode(): i[0] for i in infos}
        self.joint_index = {i[1].decode(): i[0] for i in infos}

    def set(self, q: np.ndarray, opening: float) -> None:
        import pybullet as p

        for name, value in zip(self.chain.joint_names, q):
            p.resetJointState(self.body, self.joint_index[name], float(value), physicsClientId=self.cid)
        for name, (opened, closed) in self.profile.gripper.items():
            p.resetJointState(self.body, self.joint_index[name], opened + opening * (closed - opened), physicsClientId=self.cid)

    def link_pose(self, link: str) -> np.ndarray:
        """world_T_link (4, 4) of a robot link as PyBullet has it."""
        import pybullet as p
        from scipy.spatial.transform import Rotation

        s = p.getLinkState(self.body, self.link_index[link], computeForwardKinematics=True, physicsClientId=self.cid)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(s[5]).as_matrix()
        T[:3, 3] = s[4]
        return T

    def covered_links(self) -> list[int]:
        """PyBullet indices of the links the spheres cover: the chain links with spheres and the gripper's links."""
        return ([self.link_index[l] for l in sorted(set(self.chain.collision_spheres.links))]
                + [self.joint_index[j] for j in self.profile.gripper])


@pytest.fixture(scope="module")
def client():
    """A PyBullet DIRECT client for the module's tests."""
    import pybullet as p

    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


@pytest.fixture
def profiled_body():
    """:class:`ProfiledBody`, to load a robot profile in a client: ``profiled_body(client, name)``."""
    return ProfiledBody


@dataclass(frozen=True)
class CliRun:
    """One in-process run of the command line: its exit code and what it printed (as ``subprocess.run`` returns)."""

    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def run_cli(capsys, monkeypatch):
    """``run_cli(*args, cwd=None)``: ``dbnimit ARGS`` through :func:`dbnimit.cli.main` in this process -> :class:`CliRun`.

    The same parser, commands and error boundary as the console script, without an interpreter start and the
    imports (1-3 s) per call; for tests of a command's behaviour. tests/test_packaging.py runs the console script
    itself, and the tests of signals and interrupted workers run true subprocesses."""
    from dbnimit.cli import main

    def run(*args, cwd: Path | None = None) -> CliRun:
        if cwd is not None:
            monkeypatch.chdir(cwd)
        capsys.readouterr()
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:            # argparse's usage errors exit as the console script would
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        out = capsys.readouterr()
        return CliRun(code, out.out, out.err)

    return run


@pytest.fixture(scope="session")
def _pick_and_place_source(tmp_path_factory) -> Path:
    """Made once per session by the commands: ``demos/`` (2 HAL demonstrations of pick-and-place, seed 0) and
    ``pp.skill.npz`` learned from them. Read only: tests get a copy (:func:`pick_and_place_files`)."""
    from dbnimit.cli import main

    root = tmp_path_factory.mktemp("pick_and_place_source")
    assert main(["demonstrate", "pick_and_place", "-o", str(root / "demos"), "--demos", "2"]) == 0
    assert main(["learn", "pick_and_place", str(root / "demos"), "-o", str(root / "pp.skill.npz")]) == 0
    return root


@pytest.fixture(scope="session")
def pick_and_place_files(_pick_and_place_source):
    """``pick_and_place_files(folder)``: copy the session's ``demos/`` and ``pp.skill.npz`` into ``folder`` (the
    same files ``dbnimit demonstrate pick_and_place --demos 2`` and ``dbnimit learn`` write) and return it.
    The demonstrator's runs cost seconds each; the modules that need these files share one set."""

    def copy(folder: Path) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copytree(_pick_and_place_source / "demos", folder / "demos")
        shutil.copy2(_pick_and_place_source / "pp.skill.npz", folder / "pp.skill.npz")
        return folder

    return copy

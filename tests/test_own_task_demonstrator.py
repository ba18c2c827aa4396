"""A task file of the user's own brings its demonstrator: retargeting (the script's hand_T_tool), the frames of its
bodies and the synthetic task-space demonstrations are found through the file's ``demonstrator.script``, never
through the task's name; a script of the user's own is a plug-in (kind ``demonstrators``)."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial.transform import Rotation

import dbnimit as dbn
from dbnimit import plugins, tasks
from dbnimit.demonstrator import demonstrate, scripts
from dbnimit.demonstrator.scripts import pick_and_place
from dbnimit.errors import ConfigError, DataError
from dbnimit.execution.retarget import add_frames, hand_T_tool, retarget
from dbnimit.execution.synthetic import synthetic_demonstrations


def _own_copy(tmp_path, shipped: str, name: str, replace: tuple[str, str] | None = None):
    """The shipped task file under another task name (and file name) in ``tmp_path``."""
    text = tasks.path(shipped).read_text()
    assert f"name: {shipped}\n" in text
    text = text.replace(f"name: {shipped}\n", f"name: {name}\n", 1)
    if replace is not None:
        assert replace[0] in text
        text = text.replace(*replace)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path


@pytest.fixture
def clean(monkeypatch):
    """No plug-in folders of an earlier test; caches forgotten before and after."""
    monkeypatch.delenv(plugins.ENV_VAR, raising=False)
    monkeypatch.setattr(plugins, "_added", [])
    plugins.refresh()
    yield
    plugins.refresh()


@pytest.mark.parametrize("shipped", ["pick_and_place", "pouring", "whiteboard"])
def test_a_renamed_copy_generates_the_shipped_tasks_synthetic_demonstrations(tmp_path, shipped):
    own = _own_copy(tmp_path, shipped, f"my_{shipped}")
    mine = synthetic_demonstrations(own, 2, seed=5, samples=40)
    theirs = synthetic_demonstrations(shipped, 2, seed=5, samples=40)
    for a, b in zip(mine, theirs):
        assert a.metadata["task"] == f"my_{shipped}" and b.metadata["task"] == shipped
        assert_array_equal(a.effector.position, b.effector.position)
        assert sorted(a.objects) == sorted(b.objects)
        for name in a.objects:
            assert_array_equal(a.objects[name].position, b.objects[name].position)
        assert retarget(a, own).objects.keys() == a.objects.keys()   # not the demonstrator's: nothing to add


def test_a_renamed_copy_is_demonstrated_and_retargeted_by_its_script(tmp_path):
    own = _own_copy(tmp_path, "pick_and_place", "my_pick")
    run = demonstrate(own, 1, seed=2, progress=False)[0]
    assert run.truth.metadata["task"] == "my_pick"
    demo = retarget(run.truth, own)
    k = int(np.flatnonzero(np.diff(run.truth.grasp) > 0)[0]) + 1        # just after the grasp
    offset = demo.effector.position[k] - run.truth.objects["object"].position[k]
    assert_allclose(offset, [0.0, 0.0, pick_and_place.GRASP_HEIGHT], atol=2e-3)
    tool_z = Rotation.from_quat(demo.effector.orientation[k]).apply([0, 0, 1])
    assert_allclose(tool_z, [0, 0, -1], atol=1e-6)                      # pointing down at the box
    assert_allclose(demo.metadata["retargeted"]["hand_T_tool"], hand_T_tool("pick_and_place"), atol=1e-6)


def test_frames_of_a_renamed_body_follow_the_task_file(tmp_path):
    """The whiteboard copied with its board renamed 'panel': the corners are added from the panel's frame and its
    size in the metadata (``panel_size``), at the file's points."""
    text = tasks.path("whiteboard").read_text().replace("name: whiteboard\n", "name: wipe_panel\n", 1)
    for field in ("name", "object", "surface"):
        text = text.replace(f"{field}: board", f"{field}: panel")
    path = tmp_path / "wipe_panel.yaml"
    path.write_text(text)
    quat = Rotation.from_euler("z", 30, degrees=True).as_quat()
    demo = dbn.Demonstration(t=np.linspace(0, 1, 5), effector=dbn.Trajectory(position=np.zeros((5, 3))),
                             objects={"panel": dbn.Trajectory(position=[0.5, 0.1, 1.0], orientation=quat)},
                             name="d", metadata={"context": {"panel_size": [0.3, 0.2]}})
    out = add_frames(demo, path)
    assert list(out.objects) == ["panel", "corner_ul", "corner_ur", "corner_lr", "corner_ll"]
    R = Rotation.from_quat(quat)
    assert_allclose(out.objects["corner_lr"].position[0], np.array([0.5, 0.1, 1.0]) + R.apply([0.3, 0.2, 0.0]),
                    atol=1e-12)
    assert add_frames(out, path) is out                                  # nothing missing: unchanged
    with pytest.raises(DataError, match="panel_size"):
        add_frames(dbn.Demonstration(t=demo.t, effector=demo.effector, objects=demo.objects, name="n"), path)


SCRIPT = '''
"""A test plug-in demonstrator script: the shipped pick-and-place, its tool 1 cm further along the hand's axis."""
import numpy as np

from dbnimit.demonstrator.scripts import pick_and_place as base

NAME = "lower_grip"
sample_context, script, bodies, synthetic = base.sample_context, base.script, base.bodies, base.synthetic


def hand_T_tool():
    T = base.hand_T_tool()
    T[:3, 3] += 0.01 * T[:3, 2]
    return T
'''


def test_a_script_of_the_users_own_is_a_plug_in_named_by_the_task_file(tmp_path, clean):
    folder = tmp_path / "my_plugins" / "demonstrators"
    folder.mkdir(parents=True)
    (folder / "lower_grip.py").write_text(textwrap.dedent(SCRIPT))
    own = _own_copy(tmp_path, "pick_and_place", "my_pick", ("  script: pick_and_place", "  script: lower_grip"))
    own.write_text("plugins: my_plugins\n" + own.read_text())
    task = dbn.Task.load(own)
    assert task.demonstrator.script == "lower_grip" and "lower_grip" in scripts.available()
    T, base = hand_T_tool(task), hand_T_tool("pick_and_place")
    assert_allclose(T[:3, 3] - base[:3, 3], 0.01 * base[:3, 2], atol=1e-12)
    assert len(synthetic_demonstrations(task, 1, samples=20)) == 1


def test_a_script_without_the_protocol_is_refused_naming_what_is_missing(tmp_path, clean):
    folder = tmp_path / "p" / "demonstrators"
    folder.mkdir(parents=True)
    (folder / "half_done.py").write_text('NAME = "half_done"\n\ndef script(context):\n    return None\n')
    plugins.add_folder(tmp_path / "p")
    with pytest.raises(ConfigError, match="sample_context, bodies, hand_T_tool"):
        scripts.get("half_done")
    with pytest.raises(ConfigError, match="expected one of .*pick_and_place"):
        scripts.get("no_such_script")

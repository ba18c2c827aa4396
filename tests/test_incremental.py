"""Skill.update(demo): one more demonstration from the skill's statistics, against a full re-learn."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

import dbnimit as dbn
from dbnimit import DataError, Demonstration, Skill, Task, Trajectory
from dbnimit.cli import main

RNG = np.random.default_rng(7)
TOL = dict(rtol=1e-8, atol=1e-10)
"""The stated tolerance of an update against a re-learn (exact sums; only rounding differs)."""


def _rot2(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def _reach(i: int, steps: int = 50) -> Demonstration:
    """A 2-D reach to a rotated target frame, approaching along its second axis, start frame at the first point."""
    rng = np.random.default_rng(i)
    target, angle = rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)
    s = np.linspace(0, 1, steps)
    local = np.stack([0.3 * np.sin(np.pi * s) + rng.normal(0, 0.05), -(1 - s) * 2.0], axis=1)
    x = target + local @ _rot2(angle).T + rng.normal(0, 0.01, (steps, 2))
    heading = np.full(steps, angle + 0.1 * rng.normal())
    return Demonstration(np.linspace(0, 2 + 0.2 * rng.random(), steps), Trajectory(x, heading),
                         {"target": Trajectory(target, np.array(angle)), "start": Trajectory(x[0], np.array(0.0))},
                         name=f"d{i}")


def _task(**kernel) -> Task:
    return Task.from_dict({
        "name": "reach2d", "robot": "point", "dim": 2, "objects": ["start", "target"],
        "relations": [{"object": "start", "reference": "initial", "frame": "object"},
                      {"object": "target", "reference": "initial", "frame": "object", "dims": "pose"}],
        "alignment": {"method": "none"}, "kernel": {"bandwidth": 0.05, **kernel}, "reproduction": {"steps": 40}})


def _assert_same(a: Skill, b: Skill, tol=TOL) -> None:
    assert a.demo_names == b.demo_names
    assert a.duration == pytest.approx(b.duration, rel=1e-12)
    for ra, rb in zip(a.relations, b.relations):
        assert_allclose(ra.mean, rb.mean, **tol)
        assert_allclose(ra.var, rb.var, **tol)
        assert_allclose(ra.demos, rb.demos, **tol)
        if rb.rot_mean is not None:
            # q and -q are the same rotation
            assert_allclose(np.abs(np.sum(ra.rot_mean * rb.rot_mean, axis=1)), 1.0, atol=1e-9)
    for name in b.objects:
        for key in ("initial_mean", "initial_std", "final_mean", "final_std"):
            assert_allclose(getattr(a.objects[name], key), getattr(b.objects[name], key), rtol=1e-7, atol=1e-9)
    if b.relation_covariance is not None:
        assert_allclose(a.relation_covariance, b.relation_covariance, **tol)
    if b.joints is not None:
        assert_allclose(a.joints.mean, b.joints.mean, **tol)
        assert_allclose(a.joints.var, b.joints.var, **tol)
    if b.grasp is not None:
        assert_allclose(a.grasp, b.grasp, **tol)


@pytest.mark.parametrize("kernel", [{}, {"regression": "ll", "covariance": "joint", "shrinkage": 0.2}])
def test_updates_equal_a_full_relearn(kernel):
    """Learn from 2, add 3 one by one: the same constraints (object-frame relations, a 2-D pose relation, local-linear
    regression, joint covariance) as learning from all 5 at once."""
    task = _task(**kernel)
    demos = [_reach(i) for i in range(5)]
    skill = dbn.learn(task, demos[:2])
    for d in demos[2:]:
        skill = skill.update(d)
    _assert_same(skill, dbn.learn(task, demos))


def test_update_leaves_the_old_skill_unchanged():
    task = _task()
    demos = [_reach(i) for i in range(4)]
    skill = dbn.learn(task, demos[:3])
    before = skill.relations[0].mean.copy()
    skill.update(demos[3])
    assert_allclose(skill.relations[0].mean, before, rtol=0, atol=0)
    _assert_same(skill, dbn.learn(task, demos[:3]))


def test_update_refits_the_trajectory_model():
    task = _task()
    demos = [_reach(i) for i in range(6)]
    skill = dbn.learn(task, demos[:4], trajectory=True).update(demos[4]).update(demos[5])
    full = dbn.learn(task, demos, trajectory=True)
    for key in ("gain", "residual_mean", "basis", "white", "feature_mean", "feature_scale"):
        assert_allclose(np.abs(getattr(skill.trajectory, key)), np.abs(getattr(full.trajectory, key)), rtol=1e-7,
                        atol=1e-9)


def _robot_demos(n: int, T: int = 50) -> list[Demonstration]:
    demos = []
    for i in range(n):
        t = np.linspace(0, 2 + 0.1 * i, T)
        q = np.stack([np.pi - 0.05 + 0.1 * np.sin(t) * (i % 2 * 2 - 1), 0.3 * t + 0.01 * i], axis=1)
        grasp = (t > t[-1] * (0.45 + 0.02 * i)).astype(float)
        x = np.c_[t, t * (1 + 0.05 * i), t]
        demos.append(Demonstration(t, Trajectory(x), {"mug": Trajectory(np.array([1.0, 0.1 * i, 0]))},
                                   joints=q, grasp=grasp, name=f"demo_{i}"))
    return demos


def _robot_task(method: str = "none") -> Task:
    return Task.from_dict({"name": "pick", "robot": "zora", "objects": ["mug"], "relations": [{"object": "mug"}],
                           "joint_constraints": "on", "alignment": {"method": method}, "reproduction": {"steps": 40}})


def test_joints_across_pi_and_grasp_equal_a_relearn():
    demos = _robot_demos(5)
    skill = dbn.learn(_robot_task(), demos[:3]).update(demos[3]).update(demos[4])
    _assert_same(skill, dbn.learn(_robot_task(), demos))


def test_3d_pose_relation_is_close_to_a_relearn():
    """3-D rotations: the tangent moments are shifted to the new mean to first order; the positions stay exact."""
    true_rel = Rotation.from_rotvec([0.3, -0.2, 2.5])
    demos = []
    for i in range(6):
        T = 40
        obj_rot = Rotation.random(random_state=i)
        ee_rot = obj_rot * true_rel * Rotation.from_rotvec(0.05 * RNG.standard_normal((T, 3)))
        demos.append(Demonstration(np.linspace(0, 2, T), Trajectory(RNG.standard_normal((T, 3)), ee_rot.as_quat()),
                                   {"target": Trajectory(np.zeros(3), obj_rot.as_quat())}, name=f"d{i}"))
    task = Task.from_dict({"name": "t", "robot": "point", "dim": 3, "objects": ["target"],
                           "relations": [{"object": "target", "frame": "object", "dims": "pose"}],
                           "alignment": {"method": "none"}, "kernel": {"bandwidth": 0.2}})
    skill = dbn.learn(task, demos[:4]).update(demos[4]).update(demos[5])
    full = dbn.learn(task, demos)
    a, b = skill.relations[0], full.relations[0]
    assert_allclose(a.position_mean, b.position_mean, **TOL)
    assert_allclose(a.position_var, b.position_var, **TOL)
    angle = (Rotation.from_quat(a.rot_mean).inv() * Rotation.from_quat(b.rot_mean)).magnitude()
    assert np.max(angle) < 1e-9                                  # Σ w q qᵀ is exact
    assert_allclose(a.rotation_mean, b.rotation_mean, atol=1e-3)   # first order in the mean's shift
    assert_allclose(a.rotation_var, b.rotation_var, rtol=0.05)


def test_aligned_task_aligns_the_new_demo_to_the_skill_mean():
    """With alignment the update aligns only the new demo (to the mean of the aligned ones) instead of rebuilding
    the tree: not equal to a re-learn, but the difference is a small part of the constraint's spread."""
    demos = _robot_demos(6)
    skill = dbn.learn(_robot_task("dtw"), demos[:5]).update(demos[5])
    full = dbn.learn(_robot_task("dtw"), demos)
    a, b = skill.relations[0], full.relations[0]
    assert a.mean.shape == b.mean.shape and np.all(np.isfinite(a.var))
    spread = np.sqrt(b.var).max()
    assert np.max(np.abs(a.mean - b.mean)) < 0.5 * spread
    assert skill.demo_names == full.demo_names and a.demos.shape == b.demos.shape


def test_update_survives_the_skill_file(tmp_path):
    task = _task(regression="ll", covariance="joint")
    demos = [_reach(i) for i in range(4)]
    path = dbn.learn(task, demos[:3], trajectory=True).save(tmp_path / "a.skill")
    loaded = Skill.load(path)
    _assert_same(loaded.update(demos[3]), dbn.learn(task, demos))


def test_update_errors():
    demos = [_reach(i) for i in range(3)]
    gp = dbn.learn(_task(regression="gp"), demos[:2])
    with pytest.raises(DataError, match="holds no statistics"):
        gp.update(demos[2])
    skill = dbn.learn(_task(), demos[:2])
    bare = Demonstration(demos[2].t, demos[2].effector, {}, name="bare")
    with pytest.raises(DataError, match="bare: objects: expected"):
        skill.update(bare)


def test_learn_update_command(tmp_path, capsys):
    task = _task()
    demos = [_reach(i) for i in range(4)]
    skill_path = dbn.learn(task, demos[:3]).save(tmp_path / "r.skill")
    demo_path = demos[3].save(tmp_path / "d3.npz")
    assert main(["learn", "--update", str(skill_path), str(demo_path), "-o", str(tmp_path / "r4.skill")]) == 0
    assert "3 + 1 demonstrations" in capsys.readouterr().out
    _assert_same(Skill.load(tmp_path / "r4.skill"), dbn.learn(task, demos))
    assert main(["learn", "--update", str(skill_path), str(demo_path)]) == 0        # in place
    assert Skill.load(skill_path).demo_names == ["d0", "d1", "d2", "d3"]
    with pytest.raises(SystemExit) as exc:
        main(["learn", "reach2d", "--update", str(skill_path), str(demo_path)])
    assert exc.value.code == 2 and "expected only SKILL DEMO" in capsys.readouterr().err


def test_broken_statistics_in_a_skill_file_are_a_data_error(tmp_path):
    from dbnimit.fileio import load_npz, save_npz

    demos = [_reach(i) for i in range(3)]
    path = dbn.learn(_task(), demos).save(tmp_path / "a.skill")
    arrays = load_npz(path)
    arrays["statistics/positions/0/t0"] = arrays["statistics/positions/0/t0"][:5]
    save_npz(tmp_path / "b.skill", arrays)
    with pytest.raises(DataError, match="b.skill: statistics/positions/0/t0: expected finite values over 40 slices"):
        Skill.load(tmp_path / "b.skill")
    del arrays["statistics/positions/0/t0"]
    save_npz(tmp_path / "c.skill", arrays)
    with pytest.raises(DataError, match="c.skill: statistics/positions/0/t0: expected a numeric array"):
        Skill.load(tmp_path / "c.skill")

"""Kernel regression, relations (frames, rotations), circular joints, learn() and skill files."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial.transform import Rotation

import dbnimit as dbn
from dbnimit import DataError, Demonstration, Skill, Task, Trajectory
from dbnimit.learning.joints import circular_regression
from dbnimit.errors import ConfigError
from dbnimit.learning.regression import gaussian_kernel, gaussian_process, joint_covariance, local_linear, nadaraya_watson

RNG = np.random.default_rng(7)


def known_profile(n_demos=60, steps=200, seed=3):
    rng = np.random.default_rng(seed)
    t = np.tile(np.linspace(0, 1, steps), n_demos)
    mean = 0.5 * np.sin(np.pi * t)
    sigma = 0.05 + 0.2 * t
    return t, mean + sigma * rng.standard_normal(t.shape)


def test_kernel_is_normalised_gaussian_cut_at_3():
    u = np.array([0.0, 1.0, 2.99, 3.01, -3.01])
    assert_allclose(gaussian_kernel(u)[:3], np.exp(-0.5 * u[:3] ** 2) / np.sqrt(2 * np.pi))
    assert_array_equal(gaussian_kernel(u)[3:], 0.0)
    grid = np.linspace(-3, 3, 6001)
    assert abs(np.trapezoid(gaussian_kernel(grid), grid) - 0.9973) < 1e-3


def test_nadaraya_watson_recovers_known_mean_and_sigma():
    t, y = known_profile()
    q = np.linspace(0.05, 0.95, 19)
    mean, var = nadaraya_watson(q, t, y, bandwidth=0.01)
    assert_allclose(mean[:, 0], 0.5 * np.sin(np.pi * q), atol=0.03)
    assert_allclose(np.sqrt(var[:, 0]), 0.05 + 0.2 * q, rtol=0.1)
    # too wide a kernel smooths the profile away: the test above could fail
    wide, _ = nadaraya_watson(q, t, y, bandwidth=0.5)
    assert np.max(np.abs(wide[:, 0] - 0.5 * np.sin(np.pi * q))) > 0.15


def test_cut_beyond_three_bandwidths():
    t = np.array([0.0, 0.5])
    y = np.array([[10.0], [2.0]])
    mean, var = nadaraya_watson(np.array([0.31, 0.29]), t, y, bandwidth=0.1)
    assert mean[0, 0] == 2.0  # the sample at 0 is 3.1 h away: no weight
    assert 2.0 < mean[1, 0] < 10.0  # 2.9 h away: some weight


def test_variance_floor_and_no_data_is_infinite():
    t = np.linspace(0, 1, 50)
    _, var = nadaraya_watson(t, t, np.full((50, 2), 3.0), bandwidth=0.05, floor=np.array([1e-6, 4e-4]))
    assert_allclose(var, np.broadcast_to([1e-6, 4e-4], var.shape))
    mean, var = nadaraya_watson(t, np.empty(0), np.empty((0, 3)), bandwidth=0.05)
    assert var.shape == (50, 3) and np.all(np.isinf(var)) and np.all(mean == 0)
    # samples only in [0, 0.2]: beyond 0.2 + 3h there is no information
    _, var = nadaraya_watson(np.array([0.1, 0.9]), np.linspace(0, 0.2, 20), np.ones(20), bandwidth=0.05, floor=1e-6)
    assert np.isfinite(var[0, 0]) and np.isinf(var[1, 0])


def test_nan_values_are_left_out_per_dimension():
    t = np.linspace(0, 1, 100)
    y = np.stack([np.ones(100), np.where(t < 0.5, 2.0, np.nan)], axis=1)
    mean, var = nadaraya_watson(np.array([0.25, 0.9]), t, y, bandwidth=0.05)
    assert_allclose(mean[:, 0], 1.0)
    assert mean[0, 1] == pytest.approx(2.0) and np.isinf(var[1, 1])


def test_gaussian_process_tracks_the_profile_too():
    t, y = known_profile(n_demos=8, steps=50)
    q = np.linspace(0.1, 0.9, 9)
    mean, var = gaussian_process(q, t, y, lengthscale=0.05)
    assert_allclose(mean[:, 0], 0.5 * np.sin(np.pi * q), atol=0.1)
    assert np.all(var > 0)


def test_local_linear_recovers_a_linear_trend_exactly_where_nw_is_biased():
    t = np.tile(np.linspace(0, 1, 50), 3)
    y = np.stack([3.0 - 2.0 * t, 0.5 + 4.0 * t], axis=1)
    q = np.array([0.0, 0.02, 0.5, 0.97, 1.0])
    mean, var = local_linear(q, t, y, bandwidth=0.1, floor=1e-9)
    assert_allclose(mean, np.stack([3.0 - 2.0 * q, 0.5 + 4.0 * q], axis=1), atol=1e-10)
    assert_allclose(var, 1e-9)  # no residual around the line: the floor
    nw, nw_var = nadaraya_watson(q, t, y, bandwidth=0.1)
    # Nadaraya-Watson is pulled towards the interior at both ends (about 0.8 h * slope here)
    assert nw[0, 1] > 0.5 + 0.2 and nw[-1, 1] < 4.5 - 0.2
    assert abs(nw[2, 1] - 2.5) < 1e-9  # but not in the middle of a symmetric window
    assert nw_var[2, 1] > 0.1  # and it counts the slope across the window as variance


def test_local_linear_noise_variance_nan_and_no_data():
    t, y = known_profile()
    q = np.linspace(0.05, 0.95, 19)
    mean, var = local_linear(q, t, y, bandwidth=0.01)
    assert_allclose(mean[:, 0], 0.5 * np.sin(np.pi * q), atol=0.03)
    assert_allclose(np.sqrt(var[:, 0]), 0.05 + 0.2 * q, rtol=0.1)
    tt = np.linspace(0, 1, 100)
    y2 = np.stack([2.0 * tt, np.where(tt < 0.5, 1.0 + tt, np.nan)], axis=1)
    mean, var = local_linear(np.array([0.25, 0.9]), tt, y2, bandwidth=0.05)
    assert_allclose(mean[:, 0], [0.5, 1.8], atol=1e-10)
    assert mean[0, 1] == pytest.approx(1.25) and np.isinf(var[1, 1])
    mean, var = local_linear(tt, np.empty(0), np.empty((0, 2)), bandwidth=0.05)
    assert np.all(np.isinf(var)) and np.all(mean == 0)
    # all samples at one time: no line is determined, the weighted mean is used
    mean, _ = local_linear(np.array([0.5]), np.full(4, 0.5), np.array([1.0, 2.0, 3.0, 6.0]), bandwidth=0.1)
    assert mean[0, 0] == pytest.approx(3.0)


def test_joint_covariance_matches_variances_and_recovers_correlation():
    rng = np.random.default_rng(11)
    t = np.tile(np.linspace(0, 1, 100), 40)
    common = rng.standard_normal(t.shape)
    own = rng.standard_normal((t.size, 2))
    # a: trend + e1; b: -trend - 0.8 e1 + 0.6 e2  -> corr(a, b) = -0.8
    values = np.stack([t + 0.3 * common, 2.0 - t - 0.3 * (0.8 * common - 0.6 * own[:, 0]), own[:, 1]], axis=1)
    q = np.linspace(0.1, 0.9, 5)
    for method, regress in (("nw", nadaraya_watson), ("ll", local_linear)):
        cov = joint_covariance(q, t, values, 0.05, method=method, floor=1e-6)
        _, var = regress(q, t, values, 0.05, 1e-6)
        assert_allclose(np.einsum("lii->li", cov), var, rtol=1e-9)
        corr = cov[:, 0, 1] / np.sqrt(cov[:, 0, 0] * cov[:, 1, 1])
        assert_allclose(corr, -0.8, atol=0.06)
        assert np.all(np.abs(cov[:, 0, 2]) < 0.03)
    shrunk = joint_covariance(q, t, values, 0.05, method="ll", shrinkage=0.25)
    full = joint_covariance(q, t, values, 0.05, method="ll")
    assert_allclose(shrunk[:, 0, 1], 0.75 * full[:, 0, 1])
    assert_allclose(np.einsum("lii->li", shrunk), np.einsum("lii->li", full))
    far = joint_covariance(np.array([2.0]), t, values, 0.05)
    assert np.all(np.isinf(np.diag(far[0]))) and far[0, 0, 1] == 0.0
    with pytest.raises(ValueError, match="shrinkage"):
        joint_covariance(q, t, values, 0.05, shrinkage=1.5)


def test_circular_mean_across_plus_minus_pi():
    t = np.tile(np.linspace(0, 1, 50), 2)
    angles = np.concatenate([np.full(50, np.pi - 0.1), np.full(50, -np.pi + 0.1)])[:, None]
    mu, _, var = circular_regression(np.array([0.5]), t, angles, bandwidth=0.1)
    assert abs(abs(mu[0, 0]) - np.pi) < 1e-9
    assert var[0, 0] == pytest.approx(0.01)  # residuals ±0.1 around ±pi, not ±(pi - 0.1)


# ----------------------------------------------------------------------------------- relations
def point_task(relations, dim=2, **extra):
    return Task.from_dict({"name": "t", "robot": "point", "dim": dim, "objects": ["target"], "relations": relations,
                           "alignment": {"method": "none"}, "kernel": {"bandwidth": 0.05}, **extra})


def rot2(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def reach_demo(i, target, angle, transform=(0.0, np.zeros(2)), steps=60):
    """A 2-D approach to ``target`` along the target frame's second axis, optionally rigidly moved."""
    s = np.linspace(0, 1, steps)
    local = np.stack([0.3 * np.sin(np.pi * s) + 0.02 * i, -(1 - s) * 2.0], axis=1)  # in target frame
    x = target + local @ rot2(angle).T
    a, shift = transform
    x, target, angle = x @ rot2(a).T + shift, rot2(a) @ target + shift, angle + a
    return Demonstration(np.linspace(0, 3, steps), Trajectory(x),
                         {"target": Trajectory(target, np.array(angle))}, name=f"d{i}")


def test_local_frame_constraint_is_invariant_to_moving_the_demos():
    targets = [np.array([1.0, 2.0]), np.array([-1.0, 0.5]), np.array([0.0, -1.0])]
    angles = [0.0, 0.7, -1.2]
    demos = [reach_demo(i, g, a) for i, (g, a) in enumerate(zip(targets, angles))]
    moved = [reach_demo(i, g, a, transform=(2.1, np.array([5.0, -3.0]))) for i, (g, a) in enumerate(zip(targets, angles))]
    task = point_task([{"object": "target", "reference": "initial", "frame": "object"}])
    a, b = dbn.learn(task, demos).relations[0], dbn.learn(task, moved).relations[0]
    assert_allclose(a.mean, b.mean, atol=1e-9)
    assert_allclose(a.var, b.var, rtol=1e-6, atol=1e-12)
    # the learned approach: from (0.02, -2) in the target frame to (0.02, 0) (up to the kernel's boundary bias)
    assert_allclose(a.mean[0], [0.02, -2.0], atol=0.1)
    assert_allclose(a.mean[-1], [0.02, 0.0], atol=0.1)
    assert_allclose(a.mean[50], [0.32, -1.0], atol=0.02)
    # in the world frame the same demos give a different, more variable constraint
    world = dbn.learn(point_task([{"object": "target", "reference": "initial"}]), demos).relations[0]
    assert np.max(world.var[0]) > 100 * np.max(a.var[0])


def test_pose_relation_3d_recovers_mean_rotation_in_tangent_space():
    true_rel = Rotation.from_rotvec([0.3, -0.2, 2.5])
    demos = []
    for i in range(8):
        T = 40
        obj_rot = Rotation.random(random_state=i)
        noise = Rotation.from_rotvec(0.02 * RNG.standard_normal((T, 3)))
        ee_rot = obj_rot * true_rel * noise
        demos.append(Demonstration(np.linspace(0, 2, T), Trajectory(RNG.standard_normal((T, 3)), ee_rot.as_quat()),
                                   {"target": Trajectory(np.zeros(3), obj_rot.as_quat())}, name=f"d{i}"))
    task = point_task([{"object": "target", "frame": "object", "dims": "pose"}], dim=3,
                      kernel={"bandwidth": 0.2})
    rel = dbn.learn(task, demos).relations[0]
    assert rel.mean.shape == (100, 6) and rel.rot_mean.shape == (100, 4)
    err = (Rotation.from_quat(rel.rot_mean).inv() * true_rel).magnitude()
    assert np.max(err) < 0.01
    assert np.max(np.abs(rel.rotation_mean)) < 0.01
    assert_allclose(np.sqrt(rel.rotation_var), 0.02, rtol=0.25)
    assert rel.demos.shape == (8, 100, 6)


def test_pose_relation_2d_wraps_the_relative_angle():
    demos = []
    for i, off in enumerate([np.pi - 0.05, -np.pi + 0.05]):
        T = 30
        obj = 0.4 * i
        demos.append(Demonstration(np.linspace(0, 1, T), Trajectory(np.zeros((T, 2)), np.full(T, obj + off)),
                                   {"target": Trajectory(np.ones(2), np.array(obj))}, name=f"d{i}"))
    rel = dbn.learn(point_task([{"object": "target", "dims": "pose"}]), demos).relations[0]
    assert rel.mean.shape == (100, 3)
    mean_angle = Rotation.from_quat(rel.rot_mean).as_rotvec()[:, 2]
    assert_allclose(np.abs(mean_angle), np.pi, atol=1e-9)
    assert_allclose(rel.rotation_var, 0.05**2, rtol=1e-6)


# ------------------------------------------------------------------------------- learn + files
def robot_demos(n=4, T=50):
    demos = []
    for i in range(n):
        t = np.linspace(0, 2 + 0.1 * i, T)
        q = np.stack([np.pi - 0.05 + 0.1 * np.sin(t) * (i % 2 * 2 - 1), 0.3 * t], axis=1)
        grasp = (t > t[-1] / 2).astype(float)
        demos.append(Demonstration(t, Trajectory(np.c_[t, t, t]), {"mug": Trajectory(np.array([1.0, 0, 0]))},
                                   joints=q, grasp=grasp, name=f"demo_{i}"))
    return demos


def robot_task(method="none"):
    return Task.from_dict({"name": "pick", "robot": "zora", "objects": ["mug"], "relations": [{"object": "mug"}],
                           "joint_constraints": "on", "alignment": {"method": method},
                           "reproduction": {"steps": 40}})


def test_learn_joints_grasp_and_duration():
    skill = dbn.learn(robot_task(), robot_demos())
    assert skill.time.shape == (40,) and skill.duration == pytest.approx(2.15)
    assert skill.joints.mean.shape == (40, 2)
    assert np.all(np.abs(np.abs(skill.joints.mean[:, 0]) - np.pi) < 0.2)
    assert np.all(skill.joints.var[:, 0] < 0.05)  # a plain average across ±pi would give ~pi²
    assert skill.grasp[0] == pytest.approx(0.0, abs=1e-6) and skill.grasp[-1] == pytest.approx(1.0, abs=1e-6)
    assert np.all((skill.grasp >= 0) & (skill.grasp <= 1))
    assert_allclose(skill.objects["mug"].initial_mean, [1, 0, 0])


def test_learn_with_alignment():
    skill = dbn.learn(robot_task("dtw"), robot_demos())
    assert skill.relations[0].mean.shape == (40, 3) and np.all(np.isfinite(skill.relations[0].var))


def test_learn_rejects_mismatched_demos():
    demos = robot_demos()
    no_mug = Demonstration(demos[0].t, demos[0].effector, {}, joints=demos[0].joints, name="bare")
    with pytest.raises(DataError, match="bare: objects: expected 'mug'"):
        dbn.learn(robot_task(), [*demos, no_mug])
    with pytest.raises(DataError, match="expected at least one demonstration"):
        dbn.learn(robot_task(), [])


def test_skill_round_trip(tmp_path):
    skill = dbn.learn(robot_task(), robot_demos())
    path = skill.save(tmp_path / "pick.skill")
    back = Skill.load(path)
    assert back.task == Task.from_dict(skill.task.to_dict(), source=back.task.source)
    assert back.duration == skill.duration and back.demo_names == skill.demo_names
    assert_array_equal(back.time, skill.time)
    assert_array_equal(back.relations[0].mean, skill.relations[0].mean)
    assert_array_equal(back.relations[0].demos, skill.relations[0].demos)
    assert_array_equal(back.joints.var, skill.joints.var)
    assert_array_equal(back.grasp, skill.grasp)
    assert back.relations[0].key == "mug@live/world/position"


def test_kernel_keys_of_the_task_schema():
    task = point_task([{"object": "target"}], kernel={"bandwidth": 0.05, "regression": "ll", "covariance": "joint",
                                                      "shrinkage": 0.2})
    assert (task.kernel.regression, task.kernel.covariance, task.kernel.shrinkage) == ("ll", "joint", 0.2)
    assert Task.from_dict(task.to_dict()) == Task.from_dict(task.to_dict())
    assert Task.from_dict(task.to_dict()).kernel == task.kernel
    default = point_task([{"object": "target"}])
    assert (default.kernel.regression, default.kernel.covariance, default.kernel.shrinkage) == ("nw", "diagonal", 0.0)
    for kernel, key in (({"regression": "loess"}, "kernel.regression"), ({"covariance": "full"}, "kernel.covariance"),
                        ({"shrinkage": 1.5}, "kernel.shrinkage"), ({"shrinkage": -0.1}, "kernel.shrinkage")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            point_task([{"object": "target"}], kernel=kernel)


def test_learn_uses_the_tasks_regression_and_saves_the_joint_covariance(tmp_path):
    demos = [reach_demo(i, g, a) for i, (g, a) in enumerate(zip([np.array([1.0, 2.0]), np.array([-1.0, 0.5]),
                                                                  np.array([0.0, -1.0])], [0.0, 0.7, -1.2]))]
    rels = [{"object": "effector", "reference": "initial"}, {"object": "target", "reference": "initial", "frame": "object"}]
    ll = dbn.learn(point_task(rels, kernel={"regression": "ll", "covariance": "joint"}), demos)
    nw = dbn.learn(point_task(rels), demos)
    assert nw.relation_covariance is None
    # the target-frame approach is linear in time in its second coordinate: local-linear is exact at the ends
    assert_allclose(ll.relations[1].mean[[0, -1], 1], [-2.0, 0.0], atol=1e-9)
    assert abs(nw.relations[1].mean[0, 1] + 2.0) > 0.05
    assert_allclose(dbn.learn(point_task(rels), demos, regression="ll").relations[1].mean, ll.relations[1].mean)
    assert ll.relation_covariance.shape == (100, 4, 4)
    assert_allclose(np.einsum("lii->li", ll.relation_covariance)[:, 2:], ll.relations[1].var)
    back = Skill.load(ll.save(tmp_path / "reach.skill"))
    assert_array_equal(back.relation_covariance, ll.relation_covariance)
    assert back.task.kernel == ll.task.kernel


def test_bad_skill_files(tmp_path):
    skill = dbn.learn(robot_task(), robot_demos())
    path = skill.save(tmp_path / "s.skill")
    broken = tmp_path / "broken.skill"
    broken.write_bytes(path.read_bytes()[:200])
    with pytest.raises(DataError, match="broken.skill"):
        Skill.load(broken)
    arrays = dict(np.load(path, allow_pickle=False))
    meta = str(arrays["metadata"]).replace('"format_version": 1', '"format_version": 99')
    np.savez(tmp_path / "v99.npz", **{**arrays, "metadata": np.array(meta)})
    with pytest.raises(DataError, match="v99.npz: format_version: expected 1"):
        Skill.load(tmp_path / "v99.npz")
    del arrays["relations/0/var"]
    np.savez(tmp_path / "missing.npz", **arrays)
    with pytest.raises(DataError, match="missing.npz: missing field 'relations/0/var'"):
        Skill.load(tmp_path / "missing.npz")
    with pytest.raises(DataError, match="nothing.skill: file not found"):
        Skill.load(tmp_path / "nothing.skill")


def test_learn_and_plot_commands(tmp_path):
    from dbnimit.cli import main

    dbn.save_demonstrations(tmp_path / "demos", robot_demos())
    task = tmp_path / "pick.yaml"
    task.write_text("name: pick\nrobot: zora\nobjects: [mug]\nrelations: [{object: mug}]\njoint_constraints: on\n"
                    "alignment: {method: none}\nreproduction: {steps: 30}\n")
    assert main(["learn", str(task), str(tmp_path / "demos"), "-o", str(tmp_path / "pick.skill")]) == 0
    assert Skill.load(tmp_path / "pick.skill").steps == 30
    assert main(["plot", str(tmp_path / "pick.skill"), "--out", str(tmp_path / "plots")]) == 0
    pngs = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert pngs == ["grasp.png", "joints.png", "relation_mug_live_world_position.png"]
    assert all((tmp_path / "plots" / p).read_bytes()[:4] == b"\x89PNG" for p in pngs)
    assert main(["learn", str(tmp_path / "nope.yaml"), str(tmp_path / "demos"), "-o", str(tmp_path / "x")]) == 2

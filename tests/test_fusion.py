"""Point-mode fusion (product of the relations' Gaussians) and the Scene it reads poses from."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

import dbnimit as dbn
from dbnimit import Box, Demonstration, Scene, SceneError, Sphere, Task, Trajectory
from dbnimit.fusion import fuse
from dbnimit.learning import RelationConstraint, Skill


def hand_skill(relations, L=5, frame="world"):
    task = Task.from_dict({"name": "hand", "robot": "point", "dim": 2, "objects": ["a", "b"],
                           "relations": [{"object": o, "frame": frame} for o, _, _ in relations],
                           "alignment": {"method": "none"}, "reproduction": {"steps": L}})
    rels = [RelationConstraint(object=o, reference="live", frame=frame, dims="position", dim=2,
                               mean=np.tile(mu, (L, 1)), var=np.tile(var, (L, 1))) for o, mu, var in relations]
    return Skill(task=task, time=np.linspace(0, 1, L), duration=2.0, relations=rels)


def test_two_gaussian_product_by_hand():
    # a at (0, 0) predicts N((1, 0), diag(1, 4)); b at (3, 1) predicts N((3, 3), diag(3, 4))
    skill = hand_skill([("a", [1.0, 0.0], [1.0, 4.0]), ("b", [0.0, 2.0], [3.0, 4.0])])
    fused = fuse(skill, Scene(objects={"a": [0.0, 0.0], "b": [3.0, 1.0]}))
    # x: (1/1 * 1 + 1/3 * 3) / (1 + 1/3) = 1.5, var 0.75; y: (0 + 3)/2 = 1.5, var 2
    assert_allclose(fused.mean, np.tile([1.5, 1.5], (5, 1)))
    assert_allclose(fused.cov, np.tile(np.diag([0.75, 2.0]), (5, 1, 1)))
    assert_allclose(fused.t, np.linspace(0, 2, 5))


def test_object_frame_rotates_mean_and_covariance():
    skill = hand_skill([("a", [1.0, 0.0], [1.0, 4.0])], frame="object")
    angle = np.pi / 2
    fused = fuse(skill, Scene(objects={"a": {"position": [2.0, 0.0], "orientation": angle}}))
    R = np.array([[0.0, -1.0], [1.0, 0.0]])
    assert_allclose(fused.mean[0], [2.0, 1.0], atol=1e-12)
    assert_allclose(fused.cov[0], R @ np.diag([1.0, 4.0]) @ R.T, atol=1e-12)


def test_infinite_variance_carries_no_information():
    skill = hand_skill([("a", [1.0, 0.0], [1.0, 1.0]), ("b", [0.0, 0.0], [np.inf, np.inf])])
    fused = fuse(skill, Scene(objects={"a": [0.0, 0.0], "b": [50.0, 50.0]}))
    assert_allclose(fused.mean, np.tile([1.0, 0.0], (5, 1)))
    only_inf = hand_skill([("b", [0.0, 0.0], [np.inf, 1.0])])
    with pytest.raises(SceneError, match="no constraint fixes the effector"):
        fuse(only_inf, Scene(objects={"b": [0.0, 0.0]}))


def test_live_trajectory_is_followed():
    skill = hand_skill([("a", [0.0, 1.0], [1.0, 1.0])], L=11)
    path = np.stack([np.linspace(0, 10, 3), np.zeros(3)], axis=1)
    fused = fuse(skill, Scene(objects={"a": {"position": path}}))
    assert_allclose(fused.mean[:, 0], np.linspace(0, 10, 11))
    assert_allclose(fused.mean[:, 1], 1.0)


def synthetic_demo(i, start, goal, steps=80):
    s = np.linspace(0, 1, steps)
    d = goal - start
    normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    x = start + np.outer(s, d) + np.outer(np.sin(np.pi * s), normal) * 0.25 * np.linalg.norm(d)
    return Demonstration(np.linspace(0, 4 + 0.2 * i, steps), Trajectory(x),
                         {"start": Trajectory(start), "goal": Trajectory(goal, np.array(np.arctan2(d[1], d[0])))},
                         name=f"d{i}")


def test_learn_then_fuse_reproduces_the_demos_shape():
    rng = np.random.default_rng(1)
    demos = [synthetic_demo(i, rng.uniform(-1, 1, 2), rng.uniform(3, 5, 2) * rng.choice([-1, 1], 2)) for i in range(7)]
    task = Task.from_dict({"name": "arc", "robot": "point", "dim": 2, "objects": ["start", "goal"],
                           "relations": [{"object": "effector", "reference": "initial"},
                                         {"object": "goal", "reference": "initial", "frame": "object"}],
                           "alignment": {"method": "none"}, "kernel": {"bandwidth": 0.03}})
    held_out, train = demos[0], demos[1:]
    skill = dbn.learn(task, train)
    x = held_out.effector.position
    scene = Scene(objects={"start": x[0], "goal": {"position": held_out.objects["goal"].position[0],
                                                   "orientation": held_out.objects["goal"].orientation[0]}},
                  start_effector=x[0])
    fused = fuse(skill, scene)
    truth = np.stack([np.interp(skill.time, held_out.normalized_time(), x[:, k]) for k in range(2)], axis=1)
    length = np.linalg.norm(x[-1] - x[0])
    rmse = np.sqrt(np.mean(np.sum((fused.mean - truth) ** 2, axis=1)))
    assert rmse < 0.1 * length
    assert np.linalg.norm(fused.mean[0] - x[0]) < 0.03 * length  # kernel boundary bias only
    assert np.linalg.norm(fused.mean[-1] - x[-1]) < 0.05 * length
    # the arc bulges to the left of the start->goal line, as in every demo
    mid = fused.mean[len(fused.mean) // 2] - x[0]
    chord = x[-1] - x[0]
    assert chord[0] * mid[1] - chord[1] * mid[0] > 0.1 * length**2


def test_scene_validation_names_the_field():
    with pytest.raises(SceneError, match=r"objects\['mug'\].position: expected shape"):
        Scene(objects={"mug": [[[1.0]]]})
    with pytest.raises(SceneError, match=r"objects\['mug'\].orientation: expected an xyzw"):
        Scene(objects={"mug": {"position": [0, 0, 0], "orientation": [1, 0, 0]}})
    with pytest.raises(SceneError, match=r"objects\['mug'\].color: unknown key"):
        Scene(objects={"mug": {"position": [0, 0, 0], "color": "red"}})
    with pytest.raises(SceneError, match="Sphere.radius: expected a number > 0"):
        Sphere(center=[0, 0, 0], radius=-1)
    with pytest.raises(SceneError, match="Box.half_extents: expected numbers > 0"):
        Box(center=[0, 0, 0], half_extents=[1, 0, 1])
    with pytest.raises(SceneError, match="obstacles\\[0\\]: expected a Sphere, Box, Cylinder, Capsule or Convex"):
        Scene(obstacles=["rock"])
    with pytest.raises(SceneError, match="start_q: expected a finite vector"):
        Scene(start_q=[[0.0]])
    with pytest.raises(SceneError, match="one spatial dimension"):
        Scene(objects={"a": [0, 0]}, obstacles=[Sphere([0, 0, 0], 1.0)])
    skill = hand_skill([("a", [1.0, 0.0], [1.0, 1.0])])
    with pytest.raises(SceneError, match="objects: expected 'a'"):
        fuse(skill, Scene(objects={"b": [0.0, 0.0]}))


def test_scene_quaternions_are_normalised_and_box_rotates():
    scene = Scene(objects={"mug": {"position": [0, 0, 0], "orientation": [0, 0, 2, 0]}},
                  obstacles=[Box([0, 0, 0], [1, 2, 3], orientation=[0, 0, 0, 1])])
    assert_allclose(scene.objects["mug"].orientation[0], [0, 0, 1, 0])
    assert_allclose(scene.obstacles[0].rotation_matrix(), np.eye(3))
    assert scene.dim == 3


def test_block_diagonal_joint_covariance_equals_the_product():
    skill = hand_skill([("a", [1.0, 0.0], [1.0, 4.0]), ("b", [0.0, 2.0], [3.0, 4.0])], frame="object")
    scene = Scene(objects={"a": {"position": [0.0, 0.0], "orientation": 0.3},
                           "b": {"position": [3.0, 1.0], "orientation": -1.1}})
    product = fuse(skill, scene)
    skill.relation_covariance = np.tile(np.diag([1.0, 4.0, 3.0, 4.0]), (5, 1, 1))
    joint = fuse(skill, scene)
    assert_allclose(joint.mean, product.mean, atol=1e-12)
    assert_allclose(joint.cov, product.cov, atol=1e-12)
    # an infinite variance drops that row, as in the product
    skill.relation_covariance[:, 3, 3] = np.inf
    skill.relations[1].var[:, 1] = np.inf
    assert_allclose(fuse(skill, scene).mean, fuse(hand_skill_without_cov(skill), scene).mean, atol=1e-12)
    skill.relation_covariance = np.zeros((5, 3, 3))
    with pytest.raises(SceneError, match="relation_covariance: expected shape"):
        fuse(skill, scene)


def hand_skill_without_cov(skill):
    return Skill(task=skill.task, time=skill.time, duration=skill.duration, relations=skill.relations)


def interpolating_demo(i, start, goal, steps=60):
    """x(t) = start + a(t) (goal - start) + small noise: both relations' errors come from goal - start."""
    s = np.linspace(0, 1, steps)
    a = 0.5 - 0.5 * np.cos(np.pi * s)
    x = start + np.outer(a, goal - start) + 0.01 * np.random.default_rng(i).standard_normal((steps, 2))
    return Demonstration(np.linspace(0, 2, steps), Trajectory(x), {"start": Trajectory(start), "goal": Trajectory(goal)},
                         name=f"d{i}")


def test_joint_covariance_fusion_interpolates_where_the_product_is_biased():
    rng = np.random.default_rng(4)
    demos = [interpolating_demo(i, rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2) + [6.0, 0.0]) for i in range(9)]
    held_out, train = demos[0], demos[1:]

    def task(covariance):
        return Task.from_dict({"name": "lerp", "robot": "point", "dim": 2, "objects": ["start", "goal"],
                               "relations": [{"object": "start", "reference": "initial"},
                                             {"object": "goal", "reference": "initial"}],
                               "alignment": {"method": "none"},
                               "kernel": {"bandwidth": 0.03, "regression": "ll", "covariance": covariance}})

    x = held_out.effector.position
    scene = Scene(objects={"start": held_out.objects["start"].position[0], "goal": held_out.objects["goal"].position[0]})
    errors = {}
    for covariance in ("diagonal", "joint"):
        skill = dbn.learn(task(covariance), train)
        truth = np.stack([np.interp(skill.time, held_out.normalized_time(), x[:, k]) for k in range(2)], axis=1)
        errors[covariance] = np.sqrt(np.mean(np.sum((fuse(skill, scene).mean - truth) ** 2, axis=1)))
    # the product over-weights the nearer frame mid-motion (weights (1-a)^2 : a^2 instead of (1-a) : a)
    assert errors["joint"] < 0.05
    assert errors["diagonal"] > 4 * errors["joint"]

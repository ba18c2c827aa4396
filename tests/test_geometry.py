"""Tests of the shared obstacle geometry (dbnimit.geometry) behind the obstacle factors and the baselines."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

import dbnimit.factors.obstacle as obstacle_factor
from dbnimit import geometry
from dbnimit.baselines.geometry import ObstacleSet
from dbnimit.scene import Box, Sphere


def _obstacles():
    return [Sphere(center=[0.2, 0.1, 0.0], radius=0.15),
            Box(center=[-0.3, 0.0, 0.2], half_extents=[0.1, 0.2, 0.05],
                orientation=Rotation.from_euler("xyz", [0.3, -0.2, 0.7]).as_quat())]


def test_gradients_match_central_differences_in_and_outside():
    rng = np.random.default_rng(0)
    eps = 1e-7
    for ob in _obstacles():
        points = ob.center + rng.uniform(-0.25, 0.25, size=(1000, 3))
        sd, grad = geometry.signed_distance(ob, points)
        num = np.stack([(geometry.signed_distance(ob, points + eps * e)[0]
                         - geometry.signed_distance(ob, points - eps * e)[0]) / (2 * eps) for e in np.eye(3)], -1)
        smooth = np.abs(np.linalg.norm(num, axis=-1) - 1.0) < 1e-6  # a difference across a kink is shorter
        assert np.mean(smooth) > 0.95
        assert np.any(sd < 0) and np.any(sd > 0)
        assert_allclose(grad[smooth], num[smooth], atol=1e-5)
        assert_allclose(np.linalg.norm(grad, axis=-1), 1.0, atol=1e-12)


def test_box_in_2d_and_the_sphere_centre():
    box = Box(center=[1.0, 0.0], half_extents=[0.1, 0.2], orientation=np.pi / 2)  # x/y swapped
    sd, grad = geometry.signed_distance(box, np.array([[1.5, 0.0], [1.0, 0.05], [1.0, 0.0]]))
    assert_allclose(sd, [0.3, -0.05, -0.1], atol=1e-12)
    assert_allclose(grad[0], [1.0, 0.0], atol=1e-12)
    sd, grad = geometry.signed_distance(Sphere(center=[0.0, 0.0, 0.0], radius=0.1), np.zeros((1, 3)))
    assert_allclose(sd, [-0.1]) and assert_allclose(grad, [[0.0, 0.0, 1.0]])  # pushed out along +z


def test_one_implementation_serves_the_factor_and_the_baselines():
    assert obstacle_factor.signed_distance is geometry.signed_distance
    assert obstacle_factor.distances is geometry.distances
    rng = np.random.default_rng(1)
    points = rng.uniform(-0.6, 0.6, size=(7, 5, 3))
    obs = _obstacles()
    sd, gradient = geometry.distances(obs, points)
    for j, ob in enumerate(obs):
        d_j, g_j = geometry.signed_distance(ob, points)
        assert_allclose(sd[..., j], d_j, atol=1e-12)
        mask = sd[..., j] < 0.2
        assert_allclose(gradient(mask)[:, j], g_j[mask], atol=1e-12)
    near = ObstacleSet(obs).closest(points)
    assert_allclose(near.distance, sd.min(axis=-1), atol=1e-12)
    assert_allclose(ObstacleSet(obs).distance(points), near.distance, atol=1e-12)
    # the closest point lies on the nearest obstacle's surface, the point is d along the direction from it
    on_surface = np.array([geometry.signed_distance(obs[k], p)[0] for k, p in zip(near.index.ravel(),
                                                                               near.point.reshape(-1, 3))])
    assert_allclose(on_surface, 0.0, atol=1e-12)
    assert_allclose(near.point + near.distance[..., None] * near.direction, points, atol=1e-12)

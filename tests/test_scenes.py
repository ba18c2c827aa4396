"""Tests of the showcase scene builders (thesis figs 6.7, 6.8, 6.10)."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from dbnimit.bench import _scenes as scenes
from dbnimit.baselines.geometry import ObstacleSet


def test_column_is_four_stacked_spheres_between_pick_and_place():
    column = scenes.column_obstacles()
    assert len(column) == 4
    centers = np.array([s.center for s in column])
    mid = 0.5 * (scenes.PICK + scenes.PLACE)
    assert_allclose(centers[:, 1], mid[1])  # half-way along the transport direction
    assert_allclose(centers[:, 0], mid[0] + 0.06)  # 6 cm off the straight path
    assert_allclose(np.diff(centers[:, 2]), 0.08)
    # the straight transport path at transport height passes through the column's reach
    path_point = mid + [0.0, 0.0, scenes.TRANSPORT_HEIGHT]
    assert ObstacleSet(column).distance(path_point[None])[0] < 0.03


def test_u_shape_is_open_towards_the_pick_and_blocks_the_straight_path():
    u = ObstacleSet(scenes.u_shape_obstacles())
    z = scenes.PICK[2] + scenes.TRANSPORT_HEIGHT
    ys = np.linspace(scenes.PICK[1], scenes.PLACE[1], 101)
    path = np.stack([np.full_like(ys, 0.5), ys, np.full_like(ys, z)], axis=1)
    d = u.distance(path)
    inside = np.flatnonzero(d < 0)
    assert len(inside) > 0  # the straight path hits the back wall
    first_hit = ys[inside[0]]
    assert_allclose(first_hit, -0.06, atol=0.01)
    # coming from the pick the path runs between the plates before it hits the wall: a pocket
    before = (ys > first_hit) & (ys < first_hit + 0.15)
    assert np.all((d[before] >= 0) & (d[before] < 0.12))
    # above and below the pocket there are plates; sideways (in x) it is open
    pocket = np.array([0.5, first_hit + 0.08, z])
    assert u.distance(pocket[None] + [0, 0, 0.2])[0] < 0.01
    assert u.distance(pocket[None] - [0, 0, 0.1])[0] < 0.01
    assert u.distance(pocket[None] + [0.15, 0, 0])[0] > 0.05


def test_synthetic_demonstrations_pick_and_place_at_transport_height():
    demos = scenes.synthetic_demonstrations(n=4, seed=1)
    assert len(demos) == 4
    for d in demos:
        mug, eff = d.objects["mug"].position, d.effector.position
        assert_allclose(mug[-1], scenes.PLACE, atol=1e-9)  # placed on the target
        assert np.linalg.norm(mug[0, :2] - scenes.PICK[:2]) <= 0.04 * np.sqrt(2) + 1e-9
        assert_allclose(eff.max(axis=0)[2] >= scenes.PICK[2] + scenes.TRANSPORT_HEIGHT - 1e-9, True)
        held = d.grasp > 0.5
        assert_allclose(mug[held], eff[held])  # carried with the hand while grasped
        assert 10.0 <= d.t[-1] <= 14.0


def test_appearing_obstacle_event_is_mid_run_on_the_transport_path():
    show = scenes.appearing_obstacle_scene(n_demos=3)
    assert show.scene.obstacles == []
    (when, later), = show.events
    duration = np.mean([d.t[-1] for d in show.demos])
    assert_allclose(when, 0.5 * duration)
    (sphere,) = later.obstacles
    assert_allclose(sphere.center[2], scenes.PICK[2] + scenes.TRANSPORT_HEIGHT)


def test_fitted_u_shape_keeps_clear_of_pick_and_place_for_close_and_far_pairs():
    for gap in (0.20, 0.30, 0.48, 0.60):
        pick, place = np.array([0.47, gap / 2, 0.79]), np.array([0.47, -gap / 2, 0.79])
        boxes = scenes.fitted_u_shape(pick, place, 0.15, clearance=0.12)
        assert len(boxes) == 3
        u = ObstacleSet(boxes)
        # above pick and place, where the gripper comes down, nothing within 12 cm horizontally once the pair is
        # far enough apart for the U to leave that room (at 20 cm the 3 cm plates end 5.5 cm from the pick)
        columns = np.array([p + [0.0, 0.0, dz] for p in (pick, place) for dz in np.linspace(0.0, 0.3, 16)])
        assert u.distance(columns).min() >= (0.12 if gap >= 0.30 else 0.055) - 1e-9
        # and the straight transport path at the transport height still runs into the wall
        path = np.linspace(pick, place, 50) + [0.0, 0.0, 0.15]
        assert u.distance(path).min() < 0.0
    far = scenes.fitted_u_shape(np.array([0.5, 0.25, 1.0]), np.array([0.5, -0.25, 1.0]), 0.2, clearance=0.05)
    for a, b in zip(far, scenes.u_shape_obstacles(transport_height=0.2)):  # room enough: the showcase's U
        assert_allclose(a.center, b.center)
        assert_allclose(a.half_extents, b.half_extents)

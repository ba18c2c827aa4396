"""The U-shape scene (thesis fig 6.10) judged as the benchmark judges it: constraints met, no
collision in the sphere model and none when PyBullet replays the plan with Zora's real geometry."""

from __future__ import annotations

import numpy as np
import pytest

from dbnimit.bench import _scenes as scenes
from dbnimit.bench.inference import ushape_row


def _assert_goes_around(r: dict, greedy_nll: float) -> None:
    assert r["success"], r
    assert r["pybullet_colliding_samples"] == 0 and r["min_distance_pybullet_m"] > 0.0
    # the spheres cover the links: PyBullet's distance is never below the sphere model's
    assert r["min_distance_pybullet_m"] >= r["min_clearance_sphere_model_m"] - 1e-3
    assert r["nll"] < 0.01 * greedy_nll


@pytest.fixture(scope="module")
def ushape_rows():
    return ushape_row(steps=100, methods=("batch", "incremental", "greedy"))


@pytest.mark.slow
def test_greedy_is_trapped_and_batch_goes_around_without_pybullet_collision(ushape_rows):
    greedy = ushape_rows["greedy"]
    assert not greedy["success"]
    assert not greedy["checks"]["constraints_met"]  # stuck in the pocket, the place is never reached
    assert greedy["pybullet_colliding_samples"] > 0  # and PyBullet confirms it presses into the U
    _assert_goes_around(ushape_rows["batch"], greedy["nll"])


@pytest.mark.slow
def test_incremental_goes_around_without_pybullet_collision(ushape_rows):
    _assert_goes_around(ushape_rows["incremental"], ushape_rows["greedy"]["nll"])


def test_simulator_check_sees_a_link_inside_an_obstacle_and_counts_midpoints():
    from dbnimit import robots
    from dbnimit.scene import Sphere

    chain = robots.load("zora")
    q0 = np.zeros(chain.n)
    q1 = np.clip(np.full(chain.n, 0.6), chain.lower, chain.upper)
    mid = 0.5 * (q0 + q1)
    elbow = np.asarray(chain.sphere_centers(mid))[len(chain.sphere_radii) // 2]
    q = np.stack([q0, q1])
    clear = scenes.simulator_check(q, [Sphere(center=elbow + [0.0, 0.0, 3.0], radius=0.05)], between=1)
    assert clear.collision_free and clear.samples == 3 and clear.min_distance > 0.5 - 1e-9
    hit = scenes.simulator_check(q, [Sphere(center=elbow, radius=0.03)], between=1)
    assert not hit.collision_free and 1 in hit.colliding and hit.min_distance < 0.0
    # with no sample between the slices the same obstacle may go unseen at the ends only
    ends = scenes.simulator_check(q, [Sphere(center=elbow, radius=0.03)], between=0)
    assert ends.samples == 2 and 1 not in ends.colliding

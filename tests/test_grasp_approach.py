"""The grasp_approach factor: which sphere rows act at which slices, its Jacobians against central
differences, the object and size it takes, and that the pouring task names it."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from dbnimit.bench._shipped import BOTTLE_HALF
from dbnimit import robots
from dbnimit.errors import ConfigError
from dbnimit.factors import get as get_factor
from dbnimit.factors import grasp_approach
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.inference.problem import make_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import numeric_pair_jacobians, numeric_slice_jacobian
from dbnimit.task import Task
from dbnimit import tasks

ZORA = ChainKinematics(robots.load("zora"))
L = 10
GRASP = np.r_[np.zeros(6), np.ones(4)]      # closed from slice 6 on
Q0 = np.array([0.3, -0.6, 1.2, 0.2, 0.9, -0.4])


def _hand_point(q: np.ndarray) -> np.ndarray:
    """Centre of a hand sphere (moved by every joint) at q: where the test puts the object."""
    hand = grasp_approach.hand_spheres(ZORA)
    return ZORA.chain.sphere_centers(q)[np.flatnonzero(hand)[0]]


def _problem(bottle=None, glass=(1.0, 1.0, 1.0), grasp=GRASP, **params):
    bottle = _hand_point(Q0) + [0.01, 0.0, 0.0] if bottle is None else np.asarray(bottle)
    var_tight, var_loose = np.full((L, 3), 1e-6), np.full((L, 3), 1e-2)
    relations = [{"object": "glass", "mean": np.zeros((L, 3)), "var": var_loose, "obj_p": np.asarray(glass)},
                 {"object": "bottle", "mean": np.zeros((L, 3)), "var": var_tight, "obj_p": bottle}]
    settings = InferenceSettings(factors=("grasp_approach",), factor_params={"grasp_approach": params})
    return make_problem(ZORA, np.linspace(0, 3, L), relations=relations, settings=settings, grasp=grasp,
                        body_halves={"bottle": BOTTLE_HALF})     # the pouring task file's bottle


def test_masks_free_the_hand_in_the_window_and_everything_from_the_onset():
    hand = np.array([False, True, True])
    mask = grasp_approach.sphere_masks(10, onset=6, window_slices=2, hand=hand)
    assert_array_equal(mask[:4], np.ones((4, 3), bool))
    assert_array_equal(mask[4:6], np.tile(~hand, (2, 1)))
    assert not mask[6:].any()
    assert grasp_approach.grasp_onset(GRASP, L) == 6 and grasp_approach.grasp_onset(np.zeros(L), L) is None
    link6 = sum(link == "link6" for link in ZORA.chain.collision_spheres.links)   # Zora's last link: palm and fingers
    assert grasp_approach.hand_spheres(ZORA).sum() == link6 > 0


def test_rows_act_only_before_the_grasp_window():
    # window 0.25 of 9 intervals -> 2 slices: all rows at 0..3, arm rows at 4..5, none from 6 on
    p = _problem(window=0.25)
    Q = np.tile(Q0, (L, 1))
    r, _ = p.slice_residuals(Q)
    hand = grasp_approach.hand_spheres(ZORA)
    assert r.shape == (L, len(hand))
    assert np.all(r[:4, hand].max(axis=1) > 1.0)               # the hand inside the object before the window
    assert_array_equal(r[4:6, hand], 0.0)                      # freed in the window
    assert_array_equal(r[6:], 0.0)                             # nothing from the grasp on
    rp, _, _ = p.pair_residuals(Q[:-1], Q[1:])
    assert np.all(rp[:3].max(axis=1) > 1.0) and not rp[5:].any()


def test_jacobians_match_central_differences():
    p = _problem(window=0.25)
    rng = np.random.default_rng(5)
    Q = Q0 + rng.normal(0.0, 0.05, (L, ZORA.n))
    r, J = p.slice_residuals(Q)
    Qa, Qb = Q[:-1], Q[1:]
    rp, Ja, Jb = p.pair_residuals(Qa, Qb)
    assert np.count_nonzero(r) > 10 and np.count_nonzero(rp) > 10
    assert_allclose(J, numeric_slice_jacobian(p, Q), atol=1e-4)
    num_a, num_b = numeric_pair_jacobians(p, Qa, Qb)
    assert_allclose(Ja, num_a, atol=1e-4)
    assert_allclose(Jb, num_b, atol=1e-4)


def test_object_and_size_from_the_relations_and_settings():
    p = _problem()
    box = grasp_approach.approach_obstacle(p, 6)
    assert box.label == "grasp_approach:bottle" and box.kind == "box"      # the tightest relation at the grasp
    assert_allclose(box.half_extents, [0.025, 0.025, 0.10])               # the task file's bottle
    sphere = grasp_approach.approach_obstacle(_problem(radius=0.04), 6)
    assert sphere.kind == "sphere" and sphere.radius == 0.04
    named = grasp_approach.approach_obstacle(_problem(object="glass",
                                                      half_extents=[0.03, 0.03, 0.05]), 6)
    assert_allclose(named.center, [1.0, 1.0, 1.0])
    assert _problem(grasp=None).rows == 0 and _problem(grasp=np.zeros(L)).rows == 0


@pytest.mark.parametrize("params, key", [
    ({"half_extents": [0.1, -0.1, 0.1]}, "grasp_approach.half_extents"),
    ({"radius": "wide"}, "grasp_approach.radius"),
    ({"object": "cup"}, "grasp_approach.object"),
    ({"object": "glass"}, "grasp_approach.half_extents"),     # no size given for the glass
    ({"window": 1.5}, "grasp_approach.window"),
    ({"wide": 1.0}, "unknown parameter"),
])
def test_bad_parameters_are_config_errors_naming_the_key(params, key):
    with pytest.raises(ConfigError, match=key):
        _problem(**params)


def test_a_grasp_of_the_wrong_length_is_a_config_error():
    with pytest.raises(ConfigError, match="grasp"):
        _problem(grasp=np.ones(L + 1))


def test_registered_and_named_by_the_pouring_task():
    assert get_factor("grasp_approach") is grasp_approach
    assert "grasp_approach" in Task.load(tasks.path("pouring")).reproduction.factors

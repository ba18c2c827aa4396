"""The object in the gripper touching a named body (pouring's bottle against its glass): counted by ``no_contact``
with ``carried: true`` in the simulator's log and in the plan's predicted outcome."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dbnimit.errors import ConfigError
from dbnimit.execution.contexts import default_context
from dbnimit.execution.predicted import kinematic_execution, predict
from dbnimit.predicates import no_contact

L = 12
GRASP = np.r_[np.zeros(3), np.ones(6), np.zeros(3)]          # closes at slice 3, opens at slice 9


def _carry_to(context, over: np.ndarray) -> np.ndarray:
    """Tool poses (L, 4, 4): at the bottle's centre at the grasp, lifted, then carried to ``over`` (slices 5-8)."""
    bottle = context.position("bottle")
    lift = bottle + [0.0, 0.0, 0.25]
    path = [bottle, bottle, bottle, bottle, lift, over, over, over, over, lift, lift, lift]
    tip = np.tile(np.eye(4), (L, 1, 1))
    tip[:, :3, 3] = np.asarray(path, float)
    return tip


def test_a_bottle_carried_into_the_glass_is_seen_by_the_prediction_and_one_above_it_is_not():
    context = default_context("pouring")
    glass = context.position("glass")
    t = np.linspace(0.0, 11.0, L)
    dipped = kinematic_execution(context, t, np.zeros((L, 6)), _carry_to(context, glass), GRASP, np.full(L, np.inf))
    above = kinematic_execution(context, t, np.zeros((L, 6)), _carry_to(context, glass + [0, 0, 0.3]), GRASP,
                                np.full(L, np.inf))
    assert np.min(dipped.carried_distance["glass"][5:9]) < 0.0            # inside the glass's box
    assert np.all(np.isinf(dipped.carried_distance["glass"][:3]))         # nothing held before the grasp
    assert np.min(above.carried_distance["glass"]) > 0.1
    assert "bottle" not in dipped.carried_distance                        # the held object itself is not a body
    failed = predict(context, t, np.zeros((L, 6)), _carry_to(context, glass), GRASP, np.full(L, np.inf)).failed
    assert "carried object touched glass" in failed


def test_no_contact_counts_the_carried_object_only_when_asked():
    robot_clear = {"glass": np.array([0.05, 0.04, 0.03])}
    touched = SimpleNamespace(body_distance=robot_clear, carried_distance={"glass": np.array([np.inf, -0.001, 0.02])})
    clear = SimpleNamespace(body_distance=robot_clear, carried_distance={"glass": np.array([np.inf, 0.004, 0.02])})
    asked = no_contact.parse("task.yaml", {"with": "glass", "carried": True}, "success[2].no_contact", set(), {"glass"})
    plain = no_contact.parse("task.yaml", {"with": "glass"}, "success[2].no_contact", set(), {"glass"})
    assert no_contact.measure(touched, asked).failed == ["carried object touched glass"]
    assert no_contact.measure(touched, asked).metrics["min_carried_distance_to_glass_m"] == pytest.approx(-0.001)
    assert no_contact.measure(clear, asked).ok
    assert no_contact.measure(touched, plain).ok                        # the robot alone kept 3 cm from it


@pytest.mark.parametrize("value, match", [({"with": "glass", "carried": "yes"}, "carried.*true or false"),
                                          ({"with": "obstacles", "carried": True}, "always counts")])
def test_bad_carried_values_are_config_errors_naming_the_field(value, match):
    with pytest.raises(ConfigError, match=match) as err:
        no_contact.parse("task.yaml", value, "success[2].no_contact", set(), {"glass"})
    assert "task.yaml" in str(err.value) and "success[2].no_contact.carried" in str(err.value)

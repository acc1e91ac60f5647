"""Velocity and acceleration limits of your own arm: a number, one array of n, or a (min, max) pair."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rcc_gym  # noqa: F401
from rcc_gym.errors import InvalidLimitsError
from rcc_gym.robots.specs import ARM_7R

ARM = {"model_path": ARM_7R.model_path, "acceleration_limits": 10.0}
V = np.array([1.5, 1.4, 1.3, 1.2, 1.1, 1.0, 0.9])


@pytest.mark.parametrize(
    ("given", "v_min", "v_max"),
    [
        (1.5, -np.full(7, 1.5), np.full(7, 1.5)),  # a number: ±s
        (np.float32(2.0), -np.full(7, 2.0), np.full(7, 2.0)),
        (V, -V, V),  # one array of n: ± each (the form of most robot libraries)
        (list(V), -V, V),
        ((-1.5, 1.5), -np.full(7, 1.5), np.full(7, 1.5)),  # a pair of numbers
        ((-V, 2 * V), -V, 2 * V),  # a pair of arrays, asymmetric
    ],
)
def test_accepted_forms(given, v_min, v_max) -> None:
    lim = gym.make("RCC-Arm-v0", velocity_limits=given, **ARM).unwrapped.limits
    np.testing.assert_array_equal(lim.v_min, v_min)
    np.testing.assert_array_equal(lim.v_max, v_max)
    np.testing.assert_array_equal(lim.a_max, np.full(7, 10.0))


@pytest.mark.parametrize("given", ["fast", (1.0, 2.0, 3.0), np.ones(5), [[1.0], [2.0], [3.0]], {"v": 1.0}])
def test_other_forms_name_the_accepted_ones(given) -> None:
    with pytest.raises(InvalidLimitsError, match=r"velocity_limits must be a number s .* or a pair \(min, max\)"):
        gym.make("RCC-Arm-v0", velocity_limits=given, **ARM)


@pytest.mark.parametrize(
    ("given", "word"),
    [(np.zeros(7), "v_min"), (0.0, "v_min"), ((1.0, -1.0), "v_min"), ((-1.0, np.ones(3)), "shape")],
)
def test_values_are_still_checked(given, word: str) -> None:
    with pytest.raises(InvalidLimitsError, match=word):
        gym.make("RCC-Arm-v0", velocity_limits=given, **ARM)


def test_a_two_joint_arm_reads_two_positive_numbers_as_symmetric() -> None:
    from rcc_gym.robots.kinematics import limit_pair

    lo, hi = limit_pair("velocity_limits", (0.5, 1.0), 2)
    np.testing.assert_array_equal(lo, [-0.5, -1.0])
    np.testing.assert_array_equal(hi, [0.5, 1.0])
    assert limit_pair("velocity_limits", (-0.5, 1.0), 2) == (-0.5, 1.0)  # a pair
    assert limit_pair("velocity_limits", (0.5, 1.0), 3) == (0.5, 1.0)  # a pair (JointLimits refuses it)

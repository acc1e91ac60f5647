"""Validation of :class:`rcc_gym.control.JointLimits` at construction."""

from __future__ import annotations

import numpy as np
import pytest

from rcc_gym.control import JointLimits
from rcc_gym.errors import InvalidLimitsError, RccGymError

N = 3


def _valid() -> dict[str, np.ndarray]:
    """Asymmetric but valid limits of three joints."""
    return {
        "q_min": np.array([-1.0, -0.2, -2.5]),
        "q_max": np.array([0.5, 1.7, 2.5]),
        "v_min": np.array([-1.0, -0.3, -2.0]),
        "v_max": np.array([0.4, 1.5, 2.0]),
        "a_min": np.array([-5.0, -1.0, -10.0]),
        "a_max": np.array([2.0, 8.0, 10.0]),
    }


def _with(name: str, joint: int, value: float) -> dict[str, np.ndarray]:
    kwargs = _valid()
    arr = kwargs[name].copy()
    arr[joint] = value
    kwargs[name] = arr
    return kwargs


def test_asymmetric_limits_are_accepted_and_kept() -> None:
    kwargs = _valid()
    lim = JointLimits(**kwargs)
    assert lim.n == N
    for name, arr in kwargs.items():
        np.testing.assert_array_equal(getattr(lim, name), arr)
        assert getattr(lim, name).dtype == np.float64


def test_symmetric_constructor() -> None:
    lim = JointLimits.symmetric(position=[1.0, 2.0], velocity=[0.5, 1.5], acceleration=3.0)
    np.testing.assert_array_equal(lim.q_min, [-1.0, -2.0])
    np.testing.assert_array_equal(lim.v_max, [0.5, 1.5])
    np.testing.assert_array_equal(lim.a_min, [-3.0, -3.0])


def test_scalars_broadcast_to_the_size_of_q_min() -> None:
    lim = JointLimits(np.zeros(4) - 1.0, 1.0, -2.0, 2.0, -3.0, 3.0)
    assert lim.n == 4
    np.testing.assert_array_equal(lim.a_max, np.full(4, 3.0))


def test_arrays_are_read_only() -> None:
    lim = JointLimits(**_valid())
    for name in ("q_min", "q_max", "v_min", "v_max", "a_min", "a_max"):
        arr = getattr(lim, name)
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 0.0


def test_caller_arrays_are_copied() -> None:
    kwargs = _valid()
    lim = JointLimits(**kwargs)
    kwargs["q_max"][0] = 100.0  # mutating the input must not reach the limits
    assert lim.q_max[0] == 0.5


def test_dataclass_is_frozen() -> None:
    lim = JointLimits(**_valid())
    with pytest.raises(AttributeError):
        lim.q_min = np.zeros(N)  # type: ignore[misc]


@pytest.mark.parametrize(
    ("name", "joint", "value", "fragment"),
    [
        ("q_min", 1, 1.7, "q_min < q_max"),  # min == max
        ("q_min", 2, 3.0, "q_min < q_max"),  # min > max
        ("v_min", 0, 0.0, "v_min < 0"),
        ("v_min", 2, 0.1, "v_min < 0"),
        ("v_max", 1, 0.0, "v_max > 0"),
        ("v_max", 2, -1.0, "v_max > 0"),
        ("a_min", 1, 0.0, "a_min < 0"),
        ("a_max", 0, 0.0, "a_max > 0"),
        ("a_max", 2, -4.0, "a_max > 0"),
    ],
)
def test_wrong_order_or_sign_names_the_joint(name: str, joint: int, value: float, fragment: str) -> None:
    with pytest.raises(InvalidLimitsError) as info:
        JointLimits(**_with(name, joint, value))
    message = str(info.value)
    assert fragment in message
    assert f"joint {joint}" in message


@pytest.mark.parametrize("name", ["q_min", "q_max", "v_min", "v_max", "a_min", "a_max"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values_name_the_joint(name: str, bad: float) -> None:
    with pytest.raises(InvalidLimitsError) as info:
        JointLimits(**_with(name, 1, bad))
    assert name in str(info.value)
    assert "joint 1" in str(info.value)


@pytest.mark.parametrize(
    "value",
    [np.zeros((3, 1)), np.zeros(2), np.zeros(4), np.zeros((0,))],
    ids=["2d", "too-short", "too-long", "empty"],
)
def test_wrong_shapes(value: np.ndarray) -> None:
    kwargs = _valid()
    kwargs["a_max"] = value
    with pytest.raises(InvalidLimitsError, match="a_max must have shape"):
        JointLimits(**kwargs)


def test_first_array_fixes_n_and_must_be_a_vector() -> None:
    kwargs = _valid()
    kwargs["q_min"] = np.float64(-1.0)  # a scalar first argument has no n to broadcast to
    with pytest.raises(InvalidLimitsError, match="q_min must have shape"):
        JointLimits(**kwargs)


def test_non_numeric_input() -> None:
    kwargs: dict[str, object] = dict(_valid())
    kwargs["v_max"] = ["fast", "slow", "medium"]
    with pytest.raises(InvalidLimitsError, match="v_max must be an array of numbers"):
        JointLimits(**kwargs)  # type: ignore[arg-type]


def test_errors_are_package_errors_and_value_errors() -> None:
    with pytest.raises(RccGymError):
        JointLimits(**_with("a_min", 0, 1.0))
    with pytest.raises(ValueError):
        JointLimits(**_with("a_min", 0, 1.0))


def test_symmetric_rejects_non_positive_magnitudes() -> None:
    with pytest.raises(InvalidLimitsError, match="joint 1"):
        JointLimits.symmetric(position=[1.0, 0.0], velocity=1.0, acceleration=1.0)
    with pytest.raises(InvalidLimitsError, match="joint 0"):
        JointLimits.symmetric(position=[1.0, 1.0], velocity=[-1.0, 1.0], acceleration=1.0)

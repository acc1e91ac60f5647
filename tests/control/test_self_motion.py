"""Self-motion of the redundant 7R arm when the operator asks the end effector to stand still.

With ``q_b`` at the centre (20), the IVK from ``q_b`` adds task motion to the
previous velocity and keeps its null-space part: the arm goes on moving. The
``"damped_centre"`` choice must bring it to rest while holding the end
effector where it is; the centre serves as the control that shows the test
can fail.
"""

from __future__ import annotations

import numpy as np
import pytest

from rcc_gym.control import RccFilter
from rcc_gym.control.displaced import SELF_MOTION_DAMPING, damped_centre_velocity
from rcc_gym.control.ivk import normalised_weights, weighted_solve
from rcc_gym.envs import make_env
from tests.control.test_oracle import oracle_damped_centre

DT = 0.01


def _hold_still(displaced: str, seed: int, steps: int, speed: float = 0.5) -> tuple[np.ndarray, np.ndarray, float]:
    """Start with a self-motion of ``speed`` [rad/s] (largest joint), hold the end effector: (v0, v_end, drift [m])."""
    arm = make_env("7r", safety_filter=None)
    arm.reset(seed=seed)
    kin, q = arm.kinematics, arm.q.copy()
    kin.update(arm.data, q)
    jac = kin.ee_jacobian(arm.data)
    z = np.linalg.svd(jac)[2][-1]  # a direction of the Jacobian's null space
    v = speed * z / np.max(np.abs(z))
    hold = kin.forward(q)
    filt = RccFilter(arm.limits, DT, displaced=displaced)  # type: ignore[arg-type]
    v0 = v.copy()
    for _ in range(steps):
        kin.update(arm.data, q)
        res = filt.operational(q, v, kin.ee_jacobian(arm.data), hold, kin.forward)
        assert not res.fallback and not res.incompatible
        q, v = q + res.command * DT, res.command
    return v0, v, float(np.linalg.norm(kin.forward(q) - hold))


@pytest.mark.parametrize("seed", range(4))
def test_damped_centre_brings_the_self_motion_to_rest(seed: int) -> None:
    # The largest joint loses β·a·dt = 0.05 rad/s per period: 0.5 rad/s is gone after 10 periods.
    v0, v, drift = _hold_still("damped_centre", seed, steps=12)
    assert np.max(np.abs(v)) < 1e-6, v
    assert drift < 2e-3


@pytest.mark.parametrize("seed", range(4))
def test_at_the_centre_the_self_motion_goes_on(seed: int) -> None:
    """The control: the paper's centre keeps most of the self-motion, even over 0.4 s."""
    v0, v, drift = _hold_still("centre", seed, steps=40)
    assert np.linalg.norm(v) > 0.5 * np.linalg.norm(v0), (v0, v)
    assert drift < 2e-3  # the end effector is held in both cases


def test_damped_centre_is_the_centre_without_self_motion() -> None:
    """At rest, or moving along the task only, there is nothing to damp: the centre itself."""
    rng = np.random.default_rng(0)
    n, m = 7, 3
    jac = rng.normal(size=(m, n))
    lower, upper = -rng.uniform(0.05, 0.1, n), rng.uniform(0.05, 0.1, n)
    lim = make_env("7r", safety_filter=None).limits
    task_only = weighted_solve(jac, normalised_weights(upper - lower), 1e-3, rng.normal(size=m))
    for v_prev in (np.zeros(n), task_only):
        got = damped_centre_velocity(lower, upper, v_prev, jac, lim, DT, 1e-3)
        np.testing.assert_allclose(got, 0.5 * (lower + upper), atol=1e-6)  # z = O(λ²)


def test_damped_centre_moves_against_the_self_motion_within_the_box() -> None:
    rng = np.random.default_rng(1)
    n, m = 7, 3
    jac = rng.normal(size=(m, n))
    lim = make_env("7r", safety_filter=None).limits
    z = np.linalg.svd(jac)[2][-1]
    v_prev = 1.2 * z / np.max(np.abs(z))
    lower, upper = v_prev - 0.1, v_prev + 0.1  # the box away from position and velocity bounds
    got = damped_centre_velocity(lower, upper, v_prev, jac, lim, DT, 1e-3)
    shift = got - v_prev
    # Against the self-motion, by β·a·dt = 0.05 rad/s on its largest joint, and a quarter of the box kept free.
    np.testing.assert_allclose(shift, -SELF_MOTION_DAMPING * 10.0 * DT * z / np.max(np.abs(z)), atol=1e-6)
    assert np.all(got >= lower + 0.05 - 1e-12) and np.all(got <= upper - 0.05 + 1e-12)


def test_joint_velocity_requests_are_filtered_as_at_the_centre() -> None:
    rng = np.random.default_rng(2)
    lim = make_env("7r", safety_filter=None).limits
    q = rng.uniform(-1.0, 1.0, (8, 7))
    v_prev = rng.uniform(-1.0, 1.0, (8, 7))
    v_des = rng.uniform(-3.0, 3.0, (8, 7))
    a = RccFilter(lim, DT, displaced="damped_centre").joint_velocity(q, v_prev, v_des)
    b = RccFilter(lim, DT, displaced="centre").joint_velocity(q, v_prev, v_des)
    np.testing.assert_array_equal(a.command, b.command)


def test_a_pinned_joint_neither_sets_the_damping_nor_drags_the_others() -> None:
    """A joint with no room (width 0) is left out of the self-motion: the free joints' shift is the 6-joint one.

    Without the exclusion, the pinned joint's 2 rad/s counts as self-motion: it cuts κ about in half
    and shifts the free joints off their null space (the shift differs by ~0.05 rad/s).
    """
    rng = np.random.default_rng(3)
    n, m = 7, 3
    jac = rng.normal(size=(m, n))
    lim = make_env("7r", safety_filter=None).limits
    free = np.arange(1, n)
    z = np.linalg.svd(jac[:, free])[2][-1]  # a self-motion of the six free joints
    v_prev = np.concatenate([[2.0], 1.2 * z / np.max(np.abs(z))])  # joint 0 pinned at 2 rad/s
    lower, upper = v_prev - 0.1, v_prev + 0.1
    lower[0] = upper[0] = 2.0
    expected = damped_centre_velocity(lower[free], upper[free], v_prev[free], jac[:, free], _sub(lim, free), DT, 1e-3)
    got = damped_centre_velocity(lower, upper, v_prev, jac, lim, DT, 1e-3)
    np.testing.assert_allclose(got[free], expected, atol=1e-9)
    np.testing.assert_allclose(
        got, oracle_damped_centre(lower, upper, v_prev, jac, lim, DT, 1e-3), rtol=1e-9, atol=1e-12
    )


def _sub(lim, joints):  # noqa: ANN001, ANN202 - the limits of some joints only
    from rcc_gym.control import JointLimits

    return JointLimits(*(getattr(lim, k)[joints] for k in ("q_min", "q_max", "v_min", "v_max", "a_min", "a_max")))

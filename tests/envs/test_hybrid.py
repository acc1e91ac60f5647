"""Hybrid actions: an end-effector velocity on top of a joint velocity, ``v = v_q + J⁺ẋ``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rcc_gym  # noqa: F401  (registers the ids)
from rcc_gym.control import RccFilter
from rcc_gym.control.ivk import null_space_velocity, prioritized_ivk
from rcc_gym.errors import InvalidConfigError, InvalidStateError

ID = "RCC-7R-Reach-v0"


def _pinv(jac: np.ndarray) -> np.ndarray:
    return jac.T @ np.linalg.inv(jac @ jac.T)


def _start(env: gym.Env) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reset at rest mid-range; a hybrid action, and the ẋ [m/s] and v_q [rad/s] it asks."""
    env.reset(seed=0, options={"q": np.array([0.2, 0.4, -0.3, 0.8, 0.1, -0.5, 0.3])})
    arm = env.unwrapped
    action = np.array([0.02, -0.01, 0.015, 0.01, -0.02, 0.0, 0.03, 0.01, -0.01, 0.02], np.float32)
    return action, action[:3] * arm.ee_speed, arm.joint_velocity_request(action[3:].astype(np.float64))


def test_raw_hybrid_command_is_the_joint_part_plus_the_pseudo_inverse_of_the_end_effector_part() -> None:
    env = gym.make(ID, action_type="hybrid", safety_filter=None)
    action, xdot, v_q = _start(env)
    arm = env.unwrapped
    jac = arm.kinematics.ee_jacobian(arm.data)
    assert env.action_space.shape == (arm.m + arm.n,)
    env.step(action)
    np.testing.assert_allclose(arm.v, v_q + _pinv(jac) @ xdot, atol=1e-5)


def test_filtered_hybrid_command_where_nothing_binds_is_the_raw_one() -> None:
    """At rest mid-range every joint has the same room (equal weights) and a small request passes (p = 1)."""
    env = gym.make(ID, action_type="hybrid")
    action, xdot, v_q = _start(env)
    arm = env.unwrapped
    jac = arm.kinematics.ee_jacobian(arm.data)
    x0 = arm.ee_position
    *_, info = env.step(action)
    assert info["filter_p"] == 1.0
    np.testing.assert_allclose(arm.v, v_q + _pinv(jac) @ xdot, atol=1e-5)
    np.testing.assert_allclose((arm.ee_position - x0) / arm.dt, xdot + jac @ v_q, atol=2e-4)  # to first order


def test_hybrid_actions_hold_both_interfaces_and_the_joint_part_gets_out_of_a_posture_trap() -> None:
    """An episode where heading the end effector straight at the target runs the base joint into its
    limit: the same through the joint part (toward the target's configuration) reaches; no violation."""
    final = {}
    for part in ("end_effector", "joints"):
        env = gym.make(ID, action_type="hybrid", filter_kwargs={"displaced": "damped_centre"})
        env.reset(seed=1_000_036)  # an evaluation episode of `python -m train`
        arm, lim = env.unwrapped, env.unwrapped.limits
        q_star = arm.target_configuration
        for _ in range(300):
            ee, joints = np.zeros(arm.m), np.zeros(arm.n)
            if part == "end_effector":
                ee = np.clip(5.0 * (arm.target - arm.ee_position) / arm.ee_speed, -1.0, 1.0)
            else:
                step = 5.0 * (q_star - arm.q)
                joints = np.clip(np.where(step > 0.0, step / lim.v_max, -step / lim.v_min), -1.0, 1.0)
            *_, info = env.step(np.concatenate([ee, joints]).astype(np.float32))
            assert info["cost"] == 0.0
        final[part] = (info["distance"], arm.q.copy())
    distance, q = final["end_effector"]
    assert distance > 1.5 * arm.success_radius and q[0] > lim.q_max[0] - 0.02  # stopped by the base joint's limit
    assert final["joints"][0] < 0.02


def test_null_space_velocity_leaves_every_task_and_the_joints_without_room() -> None:
    rng = np.random.default_rng(0)
    jac = rng.normal(size=(5, 3, 7))
    weights = rng.uniform(0.2, 1.0, size=(5, 7))
    weights[:, 2] = 0.0  # a joint with no room
    z = rng.normal(size=(5, 7))
    null = null_space_velocity(jac, weights, 1e-4, z)
    np.testing.assert_allclose((jac @ null[..., None])[..., 0], 0.0, atol=1e-6)
    np.testing.assert_array_equal(null[:, 2], 0.0)
    ones = null_space_velocity(jac, np.ones((5, 7)), 0.0, z)  # unweighted: the orthogonal projection
    projector = np.eye(7) - np.linalg.pinv(jac) @ jac
    np.testing.assert_allclose(ones, (projector @ z[..., None])[..., 0], atol=1e-9)
    xdot = rng.normal(size=(5, 3))
    v = prioritized_ivk([(jac, xdot)], weights, 1e-4, z)
    np.testing.assert_allclose((jac @ v[..., None])[..., 0], xdot, atol=1e-5)  # the task is still met


def test_bad_null_velocity_and_filters_without_hybrid_actions_are_refused() -> None:
    env = gym.make(ID, action_type="hybrid")
    env.reset(seed=0)
    filt: RccFilter = env.get_wrapper_attr("filter")
    arm = env.unwrapped
    jac = arm.kinematics.ee_jacobian(arm.data)
    with pytest.raises(InvalidStateError, match="null_velocity"):
        filt.operational(arm.q, arm.v, jac, arm.ee_position, arm.kinematics.forward, null_velocity=np.zeros(3))
    for name in ("qp", "mink"):
        with pytest.raises(InvalidConfigError, match="action_type"):
            gym.make(ID, action_type="hybrid", safety_filter=name)

"""States set from outside that the filter cannot make compliant in time: brake, report, recover."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rcc_gym.errors import InvalidStateError

from .helpers import ACTION_TYPES, BUILTIN_IDS, WALL_ID, make

STEPS = 200


def _unstoppable(env_id: str, action_type: str, side: int, joint: int = 0):
    """An env whose joint ``joint`` is 0.01 rad from a limit, at full speed toward it.

    Joint 0 turns about the vertical axis in every arm, so moving it does not bring the
    7R arm nearer the wall. Stopping from ``v_max`` takes ``v_max²/(2·|a|)`` >= 0.1 rad.
    """
    env = make(env_id, action_type=action_type)
    env.reset(seed=0)
    arm = env.unwrapped
    lim = arm.limits
    q = 0.5 * (lim.q_min + lim.q_max)
    v = np.zeros(arm.n)
    if side > 0:
        q[joint], v[joint] = lim.q_max[joint] - 0.01, lim.v_max[joint]
    else:
        q[joint], v[joint] = lim.q_min[joint] + 0.01, lim.v_min[joint]
    arm.set_state(q, v)
    arm.set_target(arm.kinematics.forward(0.5 * (lim.q_min + lim.q_max)))
    return env


@pytest.mark.parametrize("side", [+1, -1])
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_unstoppable_state_brakes_at_maximum_then_recovers(env_id: str, action_type: str, side: int) -> None:
    env = _unstoppable(env_id, action_type, side)
    arm = env.unwrapped
    lim, dt, j = arm.limits, arm.dt, 0
    # braking a positive velocity uses a_min, a negative one a_max (12), (13)
    decel = lim.a_min[j] if side > 0 else lim.a_max[j]
    limit = lim.q_max[j] if side > 0 else lim.q_min[j]
    v0 = arm.v[j]
    brake_steps = math.ceil(abs(v0 / (decel * dt)) - 1e-9)
    overshoot_bound = v0**2 / (2 * abs(decel)) + abs(v0) * dt  # continuous stop distance + one period

    outside, excursions, flagged = [], [], []
    for k in range(STEPS):
        v_prev = arm.v.copy()
        if action_type == "joint_velocity":
            action = np.zeros(arm.n, np.float32)
            action[j] = -side  # ask the joint back into its range
        else:
            error = arm.target - arm.ee_position  # P-control to a target reached at mid-range
            action = np.clip(error / 0.05, -1.0, 1.0).astype(np.float32)
            if action_type == "hybrid":  # and the joint asked back into its range
                back = np.zeros(arm.n, np.float32)
                back[j] = -side
                action = np.concatenate([action, back])
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.all(np.isfinite(arm.v)) and np.all(np.isfinite(obs)), "the command must never be NaN"
        # the velocity and acceleration limits hold at every step, even while the position limit cannot
        assert info["cost_velocity"] == 0.0 and info["cost_acceleration"] == 0.0
        if k < brake_steps:
            # the filter brakes at its maximum: v_dec = max(v + a_min·dt, 0) for v > 0 (12), mirrored (13)
            v_dec = max(v_prev[j] + decel * dt, 0.0) if side > 0 else min(v_prev[j] + decel * dt, 0.0)
            assert arm.v[j] == pytest.approx(v_dec, abs=1e-12), f"step {k}: not braking at the maximum"
        if k == 0:
            assert info["filter_fallback"] or info["filter_incompatible"], "an unstoppable state must be reported"
        flagged.append(info["filter_fallback"] or info["filter_incompatible"])
        outside.append(info["cost_position"] > 0.0)
        excursions.append(side * (arm.q[j] - limit))

    assert any(outside), "the scenario must really overshoot the limit"
    assert max(excursions) <= overshoot_bound + 1e-12  # braking bounds the overshoot
    assert not any(flagged[brake_steps + 1 :]), "fallback/incompatible only while braking"
    last = max(k for k, out in enumerate(outside) if out)
    if action_type == "joint_velocity":
        # back in range within two braking times (stop, then return over the overshoot at the same |a|)
        assert last < 2 * brake_steps + 5
    assert last < STEPS - 20, "the position limit is kept again well before the end"
    assert not any(outside[last + 1 :])


@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", "RCC-7R-Reach-v0"])
def test_state_beyond_velocity_limit_recovers(env_id: str) -> None:
    env = make(env_id, action_type="joint_velocity")
    env.reset(seed=0)
    arm = env.unwrapped
    lim, dt = arm.limits, arm.dt
    v = 2.0 * lim.v_max  # every joint twice too fast, mid-range: 0.2 s at most to be back under v_max
    v[1::2] = 2.0 * lim.v_min[1::2]
    q = 0.5 * (lim.q_min + lim.q_max) - 0.02 * np.sign(v)  # room to brake in
    arm.set_state(q, v)
    excess = np.where(v > 0, v - lim.v_max, v - lim.v_min)  # [rad/s] beyond the limit
    steps_over = math.ceil(np.max(np.abs(excess) / np.where(v > 0, -lim.a_min, lim.a_max)) / dt)  # full braking
    costs = []
    for _ in range(80):
        v_prev = arm.v.copy()
        *_, info = env.step(np.zeros(arm.n, np.float32))
        assert np.all(np.isfinite(arm.v))
        dv = arm.v - v_prev
        assert np.all(dv >= lim.a_min * dt - 1e-12) and np.all(dv <= lim.a_max * dt + 1e-12)
        costs.append(info["cost"])
    assert costs[0] > 0.0  # it was really beyond the limit
    over = [k for k, c in enumerate(costs) if c > 0.0]
    assert max(over) < steps_over + 1 and not any(costs[steps_over + 1 :])
    np.testing.assert_array_equal(arm.v, 0.0)  # and it came to rest as asked


def test_set_state_validates_its_input() -> None:
    env = make("RCC-3R-Reach-v0")
    env.reset(seed=0)
    arm = env.unwrapped
    q = arm.q.copy()
    for bad_q, bad_v in [([0.0, 0.0], None), ([np.nan, 0.0, 0.0], None), (q, [0.0, np.inf, 0.0]), ("abc", None)]:
        with pytest.raises(InvalidStateError):
            arm.set_state(bad_q, bad_v)
        np.testing.assert_array_equal(arm.q, q)


def test_link_in_the_wall_can_be_driven_out() -> None:
    env = make(WALL_ID, action_type="joint_velocity")
    env.reset(seed=0)
    arm = env.unwrapped
    q = np.zeros(arm.n)
    q[1] = 0.7  # shoulder pitched toward the wall: a link 2-3 cm inside it
    arm.set_state(q)
    *_, info = env.step(np.zeros(arm.n, np.float32))
    assert info["cost_collision"] > 0.0 and (info["filter_fallback"] or info["filter_incompatible"])
    back = np.zeros(arm.n, np.float32)
    back[1] = -1.0  # pitch back, away from the wall
    collisions = [env.step(back)[-1]["cost_collision"] for _ in range(100)]
    assert not any(collisions[50:])


@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_target_configuration_is_where_the_target_came_from(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=3)
    arm = env.unwrapped
    q_star = arm.target_configuration
    np.testing.assert_allclose(arm.kinematics.forward(q_star), arm.target, atol=1e-12)
    assert np.all(q_star >= arm.limits.q_min) and np.all(q_star <= arm.limits.q_max)
    arm.set_target(arm.target + 0.01)  # no longer that configuration's end effector
    assert arm.target_configuration is None
    env.reset(seed=3, options={"target": arm.target})
    assert arm.target_configuration is None


def test_assigning_the_batch_state_writes_into_the_arrays_the_filter_reads() -> None:
    """``batch.q = ...`` copies into the batch's own array: the filter, bound to it, sees the new state."""
    env = make("RCC-3R-Reach-v0")
    env.reset(seed=0)
    batch = env.unwrapped.batch
    held = batch.q
    batch.q = np.tile(batch.limits.q_max - 1e-3, (1, 1))  # at rest next to the upper limits
    batch.v = np.zeros((1, batch.n))
    batch.refresh()
    assert batch.q is held
    for _ in range(20):
        *_, info = env.step(np.ones(env.action_space.shape, np.float32))
        assert info["cost"] == 0.0

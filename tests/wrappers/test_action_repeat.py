"""ActionRepeat: one decision held for several control periods, every period accounted for."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rcc_gym  # noqa: F401
from rcc_gym.envs import COST_KINDS
from rcc_gym.errors import InvalidConfigError
from rcc_gym.wrappers import ActionRepeat

ENV = "RCC-3R-Reach-v0"


@pytest.mark.parametrize("safety_filter", ["none", "rcc"])
def test_repeat_equals_the_same_action_sent_k_times(safety_filter: str) -> None:
    """Observation, summed reward and per-kind violation counts are those of k plain steps."""
    rng = np.random.default_rng(0)
    held = ActionRepeat(gym.make(ENV, safety_filter=safety_filter), repeat=4)
    plain = gym.make(ENV, safety_filter=safety_filter)
    held.reset(seed=1)
    plain.reset(seed=1)
    total_violations = 0
    for _ in range(20):
        action = rng.choice([-1.0, 1.0], size=2).astype(np.float32)  # bang-bang: the raw arm breaks limits
        obs, reward, _, _, info = held.step(action)
        rewards, counts, bad = 0.0, dict.fromkeys(COST_KINDS, 0.0), 0
        for _ in range(4):
            obs_p, r, _, _, info_p = plain.step(action)
            rewards += r
            bad += int(info_p["cost"] > 0.0)
            for kind in COST_KINDS:
                counts[kind] += info_p[f"cost_{kind}"]
        np.testing.assert_array_equal(obs, obs_p)
        assert reward == pytest.approx(rewards, rel=1e-12)
        assert {k: info[f"cost_{k}"] for k in COST_KINDS} == counts
        assert (info["control_steps"], info["violating_control_steps"]) == (4, bad)
        assert info["episode_cost"] == info_p["episode_cost"]
        total_violations += bad
    assert (total_violations > 0) == (safety_filter == "none")


def test_episode_keeps_its_length_in_seconds() -> None:
    env = ActionRepeat(gym.make(ENV), repeat=7)  # 300 periods = 42 decisions of 7 and one of 6
    env.reset(seed=0)
    decisions, periods, truncated = 0, 0, False
    while not truncated:
        *_, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        decisions += 1
        periods += info["control_steps"]
    assert (decisions, periods, info["control_steps"]) == (43, 300, 6)


@pytest.mark.parametrize("repeat", [0, -1, 2.5, True, "4"])
def test_bad_repeat_is_named(repeat: object) -> None:
    with pytest.raises(InvalidConfigError, match="repeat"):
        ActionRepeat(gym.make(ENV), repeat=repeat)  # type: ignore[arg-type]


def test_last_reward_is_the_reward_of_the_state_reached() -> None:
    """``reward="last"``: the decision's reward is the last period's; on a goal env that is compute_reward's."""
    rng = np.random.default_rng(0)
    for kwargs in ({}, {"observation_type": "goal", "reward_type": "sparse"}, {"observation_type": "goal"}):
        held = ActionRepeat(gym.make(ENV, **kwargs), repeat=4, reward="last")
        plain = gym.make(ENV, **kwargs)
        held.reset(seed=2)
        plain.reset(seed=2)
        arm = held.unwrapped
        for _ in range(30):
            action = rng.uniform(-1, 1, 2).astype(np.float32)
            obs, reward, *_, info = held.step(action)
            for _ in range(4):
                obs_p, r, *_ = plain.step(action)
            assert reward == r
            if "observation_type" in kwargs:
                assert reward == arm.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
                np.testing.assert_array_equal(obs["achieved_goal"], obs_p["achieved_goal"])


def test_goal_env_defaults_to_the_last_reward_and_refuses_the_sum() -> None:
    goal = gym.make(ENV, observation_type="goal")
    assert ActionRepeat(goal, repeat=4).reward == "last"
    assert ActionRepeat(gym.make(ENV), repeat=4).reward == "sum"
    with pytest.raises(InvalidConfigError, match="reward must be 'last' on a goal env"):
        ActionRepeat(goal, repeat=4, reward="sum")
    with pytest.raises(InvalidConfigError, match="reward must be 'sum' or 'last'"):
        ActionRepeat(gym.make(ENV), repeat=4, reward="mean")

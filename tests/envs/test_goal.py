"""The goal-conditioned observation: checkers, compute_reward equal to the reward, HER's relabelling, batched envs."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from rcc_gym.envs import ArmReachEnv
from rcc_gym.envs.goal import GOAL_KEYS, GoalArmReachEnv, GoalArmReachVectorEnv
from rcc_gym.errors import InvalidConfigError, RccGymError
from rcc_gym.robots.specs import ARM_3R

from .helpers import ALL_IDS, ENV_KWARGS, gymnasium_check, make


def goal_env(env_id: str, **kwargs: object) -> gym.Env:
    return make(env_id, observation_type="goal", **kwargs)


@pytest.mark.parametrize("env_id", ALL_IDS)
@pytest.mark.parametrize("safety_filter", ["rcc", None])
def test_gymnasium_check_env(env_id: str, safety_filter: str | None) -> None:
    env = goal_env(env_id, safety_filter=safety_filter)
    gymnasium_check(env)
    env.close()


@pytest.mark.parametrize("env_id", ALL_IDS)
@pytest.mark.parametrize("safety_filter", ["rcc", None])
def test_sb3_check_env(env_id: str, safety_filter: str | None) -> None:
    """SB3's checker sees a goal env (it has compute_reward) and checks the keys and the reward.

    It detects a goal env on ``env.unwrapped`` but then calls ``env.compute_reward`` on the env
    it was given, which Gymnasium >= 1.0 wrappers (gym.make's TimeLimit) no longer forward: on
    the made env it stops there, whatever the env. The check of the env itself passes; SB3's
    HerReplayBuffer reaches the method through ``env_method`` (get_wrapper_attr), see
    tests/train/test_train_her.py.
    """
    env = goal_env(env_id, safety_filter=safety_filter)
    assert isinstance(env.unwrapped, GoalArmReachEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env.unwrapped, warn=True)
        with pytest.raises(AttributeError, match="'TimeLimit' object has no attribute 'compute_reward'"):
            sb3_check_env(env, warn=True)
    assert env.get_wrapper_attr("compute_reward") == env.unwrapped.compute_reward
    env.close()


def test_the_flat_env_is_no_goal_env() -> None:
    env = make("RCC-3R-Reach-v0")
    assert not hasattr(env.unwrapped, "compute_reward")  # SB3 would take it for a goal env
    assert isinstance(env.observation_space, gym.spaces.Box)


def test_observation_entries() -> None:
    """``observation`` is [q, v]; the goals are the end effector and the target, as the flat observation has them."""
    goal, flat = goal_env("RCC-7R-Wall-v0"), make("RCC-7R-Wall-v0")
    g, _ = goal.reset(seed=3)
    f, _ = flat.reset(seed=3)
    n, m = goal.unwrapped.n, goal.unwrapped.m
    assert tuple(g) == ("observation", "achieved_goal", "desired_goal") == GOAL_KEYS
    for _ in range(20):
        np.testing.assert_array_equal(g["observation"], f[: 2 * n])
        np.testing.assert_array_equal(g["achieved_goal"], goal.unwrapped.ee_position)
        np.testing.assert_array_equal(g["desired_goal"], goal.unwrapped.target)
        np.testing.assert_array_equal(g["achieved_goal"].astype(np.float32), f[2 * n : 2 * n + m])
        np.testing.assert_array_equal(g["desired_goal"].astype(np.float32), f[2 * n + m : 2 * n + 2 * m])
        action = np.full(m, 0.3, dtype=np.float32)
        g, *_ = goal.step(action)
        f, *_ = flat.step(action)


@pytest.mark.parametrize("env_id", ALL_IDS)
@pytest.mark.parametrize("success_bonus", [0.0, 1.0])
@pytest.mark.parametrize("safety_filter", ["rcc", None])
def test_compute_reward_is_the_reward(env_id: str, success_bonus: float, safety_filter: str | None) -> None:
    """Step by step, and over the whole episode in one batched call as HerReplayBuffer makes it."""
    env = goal_env(env_id, success_bonus=success_bonus, safety_filter=safety_filter)
    arm = env.unwrapped
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=1)
    achieved, desired, rewards, infos = [], [], [], []
    for k in range(300):
        # Half the episode heads for the target, so that the success bonus is earned too.
        toward = np.clip(5.0 * (obs["desired_goal"] - obs["achieved_goal"]) / arm.ee_speed, -1, 1)
        action = (toward if k % 2 else rng.uniform(-1, 1, arm.m)).astype(np.float32)
        if arm.action_type != "operational":
            action = env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        assert reward == arm.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert isinstance(arm.compute_reward(obs["achieved_goal"], obs["desired_goal"], info), float)
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    batched = arm.compute_reward(np.array(achieved), np.array(desired), np.array(infos))
    assert batched.shape == (len(rewards),)
    np.testing.assert_array_equal(batched, rewards)
    env.close()


def test_compute_reward_shapes_and_bad_goals() -> None:
    arm = goal_env("RCC-7R-Reach-v0").unwrapped
    a, d = np.zeros((5, 2, 3)), np.ones((5, 2, 3))
    assert arm.compute_reward(a, d, None).shape == (5, 2)
    np.testing.assert_allclose(arm.compute_reward(a, d, None), -np.sqrt(3.0))
    bonus = goal_env("RCC-7R-Reach-v0", success_bonus=1.0, distance_weight=2.0).unwrapped
    near = np.array([[0.0, 0.0, 0.019], [0.0, 0.0, 0.021]])  # success_radius 0.02 m: in, out
    np.testing.assert_allclose(bonus.compute_reward(near, np.zeros((2, 3)), None), [1.0 - 0.038, -0.042])
    for bad in (np.zeros(2), np.zeros((4, 3)), np.zeros(())):
        with pytest.raises(InvalidConfigError, match="achieved_goal and desired_goal"):
            arm.compute_reward(bad, np.ones(3), {})


@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", "RCC-7R-Wall-v0"])
@pytest.mark.parametrize("safety_filter", ["rcc", None])
def test_relabelled_goal_is_the_reward_of_that_target(env_id: str, safety_filter: str | None) -> None:
    """What HER stores is exact: the same state and action toward another target give compute_reward's value.

    The command does not depend on the target, so the step is the same motion;
    only the reward changes, and it is compute_reward(achieved, new target).
    """
    env = goal_env(env_id, success_bonus=1.0, safety_filter=safety_filter)
    arm = env.unwrapped
    rng = np.random.default_rng(7)
    env.reset(seed=2)
    env.action_space.seed(2)
    bonus_earned = 0
    for _ in range(100):
        q, v, target = arm.q, arm.v, arm.target
        action = env.action_space.sample()
        obs, _, _, _, info = env.step(action)
        q_after, v_after = arm.q, arm.v
        # Relabel: a goal near where the step ended (within the success radius or not).
        new_goal = obs["achieved_goal"] + rng.normal(0.0, 0.015, arm.m)
        relabelled = arm.compute_reward(obs["achieved_goal"], new_goal, info)
        bonus_earned += relabelled > 0.0
        # Replay the step from the same state toward the new target.
        arm.set_state(q, v)
        arm.set_target(new_goal)
        replay, replay_reward, _, _, replay_info = env.step(action)
        np.testing.assert_array_equal(arm.q, q_after)
        np.testing.assert_array_equal(arm.v, v_after)
        np.testing.assert_array_equal(replay["achieved_goal"], obs["achieved_goal"])
        assert replay_reward == relabelled
        assert replay_info["cost"] == info["cost"]
        arm.set_target(target)  # the episode goes on toward its own target
    assert 0 < bonus_earned < 100  # both branches of the reward were replayed
    env.close()


def test_goal_refuses_joint_shaping_and_unknown_types() -> None:
    with pytest.raises(InvalidConfigError, match="joint_shaping must be 0 with observation_type='goal'"):
        goal_env("RCC-3R-Reach-v0", joint_shaping=1.0)
    for bad in ("dict", None, 1):
        with pytest.raises(RccGymError, match=r"observation_type must be one of \('flat', 'goal'\)"):
            make("RCC-3R-Reach-v0", observation_type=bad)
        with pytest.raises(RccGymError, match=r"observation_type must be one of \('flat', 'goal'\)"):
            gym.make_vec("RCC-3R-Reach-v0", 2, vectorization_mode="vector_entry_point", observation_type=bad)
    with pytest.raises(InvalidConfigError, match="GoalArmReachEnv"):
        ArmReachEnv(ARM_3R, observation_type="goal")
    with pytest.raises(InvalidConfigError, match="observation_type must be 'goal'"):
        GoalArmReachEnv(ARM_3R, observation_type="flat")


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_batched_env(env_id: str) -> None:
    """gym.make_vec: Dict observations (N, ...), compute_reward on (N, m) goals equal to the step's rewards."""
    kwargs = {"observation_type": "goal", "success_bonus": 1.0, **ENV_KWARGS[env_id]}
    venv = gym.make_vec(env_id, 3, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(venv.unwrapped, GoalArmReachVectorEnv)
    obs, _ = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    single = goal_env(env_id, success_bonus=1.0)
    single_obs, _ = single.reset(seed=1)
    for key in GOAL_KEYS:  # env 1 is seeded 1: the same episode as the single env's
        np.testing.assert_array_equal(obs[key][1], single_obs[key])
    venv.action_space.seed(0)
    for _ in range(30):
        actions = venv.action_space.sample()
        obs, rewards, *_, infos = venv.step(actions)
        assert venv.observation_space.contains(obs)
        recomputed = venv.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], infos)
        np.testing.assert_array_equal(recomputed, rewards)
        single_obs, single_reward, *_ = single.step(actions[1])
        assert single_reward == rewards[1]
        for key in GOAL_KEYS:
            np.testing.assert_array_equal(obs[key][1], single_obs[key])
    venv.close()


def test_batched_env_same_step_final_observations() -> None:
    """SAME_STEP autoreset (SB3's): each ended env's final observation is its own goal dict."""
    options = {"observation_type": "goal", "autoreset_mode": AutoresetMode.SAME_STEP, "max_episode_steps": 5}
    venv = gym.make_vec("RCC-3R-Reach-v0", 2, vectorization_mode="vector_entry_point", **options)
    venv.reset(seed=0)
    for _ in range(5):
        obs, rewards, terminated, truncated, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
    assert truncated.all()
    for i in range(2):
        final = infos["final_obs"][i]
        assert set(final) == set(GOAL_KEYS)
        assert venv.unwrapped.single_observation_space.contains(final)
        assert venv.unwrapped.compute_reward(final["achieved_goal"], final["desired_goal"], {}) == rewards[i]
    venv.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_of_single_goal_envs(mode: str) -> None:
    venv = gym.make_vec("RCC-7R-Wall-v0", 2, vectorization_mode=mode, observation_type="goal")
    obs, _ = venv.reset(seed=0)
    assert set(obs) == set(GOAL_KEYS) and obs["desired_goal"].shape == (2, 3)
    obs, rewards, *_ = venv.step(venv.action_space.sample())
    assert venv.observation_space.contains(obs)
    venv.close()


@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", "RCC-7R-Wall-v0"])
@pytest.mark.parametrize("safety_filter", ["rcc", None])
def test_sparse_reward_is_minus_one_until_success(env_id: str, safety_filter: str | None) -> None:
    """``reward_type="sparse"``: -1 outside the success radius, 0 inside; compute_reward gives it back exactly."""
    env = goal_env(env_id, reward_type="sparse", safety_filter=safety_filter)
    arm = env.unwrapped
    obs, _ = env.reset(seed=3)
    seen = set()
    for _ in range(300):
        toward = np.clip(5.0 * (obs["desired_goal"] - obs["achieved_goal"]) / arm.ee_speed, -1, 1)
        obs, reward, _, truncated, info = env.step(toward.astype(np.float32))
        distance = np.linalg.norm(obs["desired_goal"] - obs["achieved_goal"])
        assert reward == (0.0 if distance < arm.success_radius else -1.0)
        assert reward == (0.0 if info["is_success"] else -1.0)
        assert reward == arm.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        seen.add(reward)
        if truncated:
            break
    assert seen == {-1.0, 0.0}  # the controller gets there: both values were checked
    far = arm.compute_reward(np.zeros((5, arm.m)), np.ones((5, arm.m)), None)
    np.testing.assert_array_equal(far, -np.ones(5))
    env.close()


def test_sparse_reward_refuses_the_dense_terms_and_unknown_types() -> None:
    for name, value in (("success_bonus", 1.0), ("distance_weight", 2.0)):
        with pytest.raises(InvalidConfigError, match="reward_type='sparse' is -1 outside success_radius"):
            goal_env("RCC-3R-Reach-v0", reward_type="sparse", **{name: value})
    with pytest.raises(RccGymError, match=r"reward_type must be one of \('dense', 'sparse'\)"):
        make("RCC-3R-Reach-v0", reward_type="binary")

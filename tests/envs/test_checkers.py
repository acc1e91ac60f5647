"""The real checkers, vector envs, pickling and seeding, for every registered id and action type."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

from rcc_gym.envs import ENV_IDS

from .helpers import ACTION_TYPES, ALL_IDS, ENV_KWARGS, gymnasium_check, make

# gym.make wraps the env (TimeLimit, OrderEnforcing, PassiveEnvChecker, the filter), and
# Gymnasium's check_env always warns once that such an env "is different from the unwrapped
# version". That warning says nothing about the env, so exactly it is let through; any other
# warning is an error. The unwrapped env is checked too, with no exception at all.

CASES = [(env_id, action_type) for env_id in ALL_IDS for action_type in ACTION_TYPES]


def test_every_registered_id_is_covered() -> None:
    assert set(ENV_IDS) == set(ALL_IDS)
    for env_id in ENV_IDS:
        assert env_id in gym.registry


@pytest.mark.parametrize(("env_id", "action_type"), CASES)
@pytest.mark.parametrize("safety_filter", ["rcc", None])
def test_gymnasium_check_env(env_id: str, action_type: str, safety_filter: str | None) -> None:
    env = make(env_id, action_type=action_type, safety_filter=safety_filter)
    gymnasium_check(env)
    env.close()


@pytest.mark.parametrize(("env_id", "action_type"), CASES)
def test_sb3_check_env(env_id: str, action_type: str) -> None:
    env = make(env_id, action_type=action_type)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", "RCC-7R-Wall-v0", "RCC-Arm-v0"])
def test_make_vec(env_id: str, mode: str) -> None:
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, **ENV_KWARGS[env_id])
    try:
        obs, infos = envs.reset(seed=0)
        assert obs.shape == (2, *envs.single_observation_space.shape)
        assert not np.array_equal(obs[0], obs[1])  # seeds 0 and 1: different starts
        envs.action_space.seed(0)
        for _ in range(5):
            obs, reward, terminated, truncated, infos = envs.step(envs.action_space.sample())
            assert obs.dtype == np.float32 and reward.shape == (2,)
            assert envs.single_observation_space.contains(obs[0])
            assert infos["cost"].shape == (2,)
            assert np.all(infos["episode_cost"] == 0.0)  # filtered: no violation
    finally:
        envs.close()


@pytest.mark.parametrize(
    ("env_id", "start_method"),
    [
        # SB3's default start method (forkserver) runs gym.make in a fresh interpreter, where
        # only the "module:id" form registers the ids (it imports rcc_gym first).
        ("rcc_gym:RCC-3R-Reach-v0", None),
        ("RCC-3R-Reach-v0", "fork"),  # a forked child inherits the registry of this process
    ],
)
def test_sb3_make_vec_env_with_subprocesses(env_id: str, start_method: str | None) -> None:
    envs = make_vec_env(
        env_id, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv, vec_env_kwargs={"start_method": start_method}
    )
    try:
        obs = envs.reset()
        assert obs.shape == (2, 12)
        for _ in range(5):
            actions = np.stack([envs.action_space.sample() for _ in range(2)])
            obs, rewards, dones, infos = envs.step(actions)
            assert rewards.shape == (2,) and not dones.any()
            assert all(info["cost"] == 0.0 and "filter_p" in info for info in infos)
    finally:
        envs.close()


def _rollout(env: gym.Env, seed: int, steps: int = 50) -> tuple[list[bytes], list[dict]]:
    """Observations (as bytes) and infos of ``steps`` random-action steps from ``reset(seed)``."""
    rng = np.random.default_rng(1000 + seed)
    obs, info = env.reset(seed=seed)
    observations, infos = [obs.tobytes()], [info]
    for _ in range(steps):
        action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs.tobytes())
        infos.append({**info, "reward": reward, "terminated": terminated, "truncated": truncated})
    return observations, infos


@pytest.mark.parametrize(("env_id", "action_type"), CASES)
def test_same_seed_same_trajectory(env_id: str, action_type: str) -> None:
    first = _rollout(make(env_id, action_type=action_type), seed=7)
    second = _rollout(make(env_id, action_type=action_type), seed=7)
    assert first[0] == second[0]  # bit for bit
    assert first[1] == second[1]  # every info entry equal (floats compared exactly)
    env = make(env_id, action_type=action_type)
    _rollout(env, seed=3)
    assert _rollout(env, seed=7) == first  # reseeding a used env replays it too
    assert _rollout(env, seed=8)[0] != first[0]  # and the seed matters


@pytest.mark.parametrize("safety_filter", ["rcc", None])
@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", "RCC-7R-Wall-v0", "RCC-Arm-v0"])
def test_pickle_round_trip_steps_identically(env_id: str, safety_filter: str | None) -> None:
    env = make(env_id, safety_filter=safety_filter)
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(10):
        env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped is not env.unwrapped
    np.testing.assert_array_equal(clone.unwrapped.q, env.unwrapped.q)
    np.testing.assert_array_equal(clone.unwrapped.v, env.unwrapped.v)
    for _ in range(40):
        action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        obs2, reward2, terminated2, truncated2, info2 = clone.step(action)
        assert obs.tobytes() == obs2.tobytes()
        assert (reward, terminated, truncated, info) == (reward2, terminated2, truncated2, info2)
    # the copy is independent: stepping it does not move the original
    q = env.unwrapped.q.copy()
    clone.step(np.ones(env.action_space.shape, np.float32))
    np.testing.assert_array_equal(env.unwrapped.q, q)


@pytest.mark.parametrize("env_id", ["RCC-7R-Reach-v0", "RCC-7R-Wall-v0"])
def test_vector_env_pickle_round_trip_steps_identically(env_id: str) -> None:
    """A pickled batched env (its filter bound to the batch's arrays) is bound again to its own copies."""
    venv = gym.make_vec(env_id, 3, vectorization_mode="vector_entry_point", max_episode_steps=7)
    venv.reset(seed=2)
    rng = np.random.default_rng(2)
    for _ in range(5):
        venv.step(rng.uniform(-1.0, 1.0, venv.action_space.shape).astype(np.float32))
    clone = pickle.loads(pickle.dumps(venv))
    q = venv.unwrapped.q
    for _ in range(12):  # across an autoreset
        actions = rng.uniform(-1.0, 1.0, venv.action_space.shape).astype(np.float32)
        first, second = clone.step(actions), venv.step(actions)
        for a, b in zip(first[:4], second[:4], strict=True):
            assert a.tobytes() == b.tobytes()
        assert first[4].keys() == second[4].keys()
        for key in first[4]:
            np.testing.assert_array_equal(first[4][key], second[4][key])
        assert not np.array_equal(venv.unwrapped.q, q)  # the original moves...
    moved = venv.unwrapped.q
    clone.step(np.ones(venv.action_space.shape, np.float32))
    np.testing.assert_array_equal(venv.unwrapped.q, moved)  # ...and stepping the copy does not move it

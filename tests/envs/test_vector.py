"""The batched env against gym.make_vec(..., "sync"): same seeds and actions, same trajectories."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rcc_gym  # noqa: F401  (registers the ids)
from rcc_gym.agents import make_agent
from rcc_gym.envs.vector import ArmReachVectorEnv
from rcc_gym.errors import InvalidActionError, InvalidConfigError

from .helpers import ACTION_TYPES, BUILTIN_IDS, CUSTOM_ARM, WALL_ID

TOL = 1e-12  # float64 internals: batched matmul/norm may round in another order than the single env's
N = 3
EPISODE = 20  # max_episode_steps: a run of 45 steps crosses two autoresets


def _pair(env_id, autoreset_mode=AutoresetMode.NEXT_STEP, num_envs=N, **kwargs):
    kwargs = {"max_episode_steps": EPISODE} | kwargs
    vec = gym.make_vec(
        env_id, num_envs, vectorization_mode="vector_entry_point", autoreset_mode=autoreset_mode, **kwargs
    )
    sync = gym.make_vec(
        env_id, num_envs, vectorization_mode="sync", vector_kwargs={"autoreset_mode": autoreset_mode}, **kwargs
    )
    assert isinstance(vec.unwrapped, ArmReachVectorEnv)
    return vec, sync


def _same_info(a, b, where=""):
    assert set(a) == set(b), f"{where}: keys {set(a) ^ set(b)}"
    for key, expected in b.items():
        got = a[key]
        if isinstance(expected, dict):
            _same_info(got, expected, f"{where}{key}.")
        elif key == "final_obs":
            for x, y in zip(got, expected, strict=True):
                assert (x is None) == (y is None)
                if y is not None:
                    np.testing.assert_array_max_ulp(x, y, maxulp=1)
        else:
            assert got.dtype == expected.dtype, f"{where}{key}: {got.dtype} != {expected.dtype}"
            if expected.dtype.kind == "f":
                np.testing.assert_allclose(got, expected, rtol=0, atol=TOL, err_msg=f"{where}{key}")
            else:
                np.testing.assert_array_equal(got, expected, err_msg=f"{where}{key}")


def _same_state(vec, sync):
    arms = [env.unwrapped for env in sync.envs]
    np.testing.assert_allclose(vec.unwrapped.q, np.stack([a.q for a in arms]), rtol=0, atol=TOL)
    np.testing.assert_allclose(vec.unwrapped.v, np.stack([a.v for a in arms]), rtol=0, atol=TOL)
    np.testing.assert_allclose(vec.unwrapped.target, np.stack([a.target for a in arms]), rtol=0, atol=TOL)


def _compare(vec, sync, actions, seed=7, agents=None):
    """Step both with the same actions (or with ``agents`` reading the sync env's observations)."""
    obs_v, info_v = vec.reset(seed=seed)
    obs_s, info_s = sync.reset(seed=seed)
    np.testing.assert_array_equal(obs_v, obs_s)
    _same_info(info_v, info_s, "reset.")
    _same_state(vec, sync)
    seen = {"done": 0}
    for t, action in enumerate(actions):
        if agents is not None:
            action = np.stack([agent(o) for agent, o in zip(agents, obs_s, strict=True)])
        obs_v, rew_v, term_v, trunc_v, info_v = vec.step(action)
        obs_s, rew_s, term_s, trunc_s, info_s = sync.step(action)
        np.testing.assert_array_max_ulp(obs_v, obs_s, maxulp=1)
        assert obs_v.dtype == obs_s.dtype == np.float32
        np.testing.assert_allclose(rew_v, rew_s, rtol=0, atol=TOL)
        np.testing.assert_array_equal(term_v, term_s)
        np.testing.assert_array_equal(trunc_v, trunc_s)
        _same_info(info_v, info_s, f"step {t}: ")
        _same_state(vec, sync)
        seen["done"] += int(np.sum(term_s | trunc_s))
        if agents is not None:
            for i in np.flatnonzero(term_s | trunc_s):
                agents[i].reset()
    return seen


def _actions(space, steps=45, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1.0, 1.0, space.shape).astype(np.float32) for _ in range(steps)]


@pytest.mark.parametrize("safety_filter", ["rcc", None])
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_same_trajectories_as_sync(env_id, action_type, safety_filter):
    vec, sync = _pair(env_id, action_type=action_type, safety_filter=safety_filter)
    seen = _compare(vec, sync, _actions(vec.action_space))
    assert seen["done"] == 2 * N  # two truncations per env, so two autoresets were compared


@pytest.mark.parametrize("stop_test", ["bound", "paper"])
@pytest.mark.parametrize(("agent", "action_type"), [("reckless", "operational"), ("bangbang", "joint_velocity")])
def test_same_trajectories_at_the_wall(stop_test, agent, action_type):
    # Operators that drive the arm at the wall, so that braking (17), the stop tests and
    # passive avoidance are exercised in the batch; "paper" uses the batched positions_at.
    kwargs = {"action_type": action_type, "filter_kwargs": {"stop_test": stop_test}, "max_episode_steps": 60}
    vec, sync = _pair(WALL_ID, **kwargs)
    agents = [make_agent(agent, env, seed=i) for i, env in enumerate(sync.envs)]
    for a in agents:
        a.reset()
    braking = []
    vec_step = vec.step

    def spy(action):
        out = vec_step(action)
        braking.append(out[4].get("filter_braking", np.zeros(N)).sum())
        return out

    vec.step = spy
    _compare(vec, sync, [None] * 130, seed=100, agents=agents)
    if agent == "reckless":
        assert sum(braking) > 0  # the stop test fired: the wall was really approached


@pytest.mark.parametrize("safety_filter", ["intuitive", "clip"])
def test_other_batched_filters(safety_filter):
    vec, sync = _pair("RCC-7R-Reach-v0", safety_filter=safety_filter)
    _compare(vec, sync, _actions(vec.action_space, steps=25))


def test_custom_arm():
    vec, sync = _pair("RCC-Arm-v0", **CUSTOM_ARM)
    _compare(vec, sync, _actions(vec.action_space, steps=25))


@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", WALL_ID])
def test_same_step_autoreset(env_id):
    vec, sync = _pair(env_id, autoreset_mode=AutoresetMode.SAME_STEP)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    seen = _compare(vec, sync, _actions(vec.action_space))
    assert seen["done"] == 2 * N


def test_disabled_autoreset_and_reset_mask():
    vec, sync = _pair("RCC-7R-Reach-v0", autoreset_mode=AutoresetMode.DISABLED, max_episode_steps=5)
    actions = _actions(vec.action_space, steps=12)
    vec.reset(seed=3)
    sync.reset(seed=3)
    for t, action in enumerate(actions):
        if t and t % 5 == 0:  # every env truncated: stepping again is an error until they are reset
            with pytest.raises(gym.error.ResetNeeded):
                vec.step(action)
            for mask in ([True, False, True], [False, True, False]):
                obs_v, info_v = vec.reset(options={"reset_mask": np.array(mask)})
                obs_s, info_s = sync.reset(options={"reset_mask": np.array(mask)})
                np.testing.assert_array_equal(obs_v, obs_s)
                _same_info(info_v, info_s, f"masked reset {mask}: ")
        out_v, out_s = vec.step(action), sync.step(action)
        np.testing.assert_array_max_ulp(out_v[0], out_s[0], maxulp=1)
        np.testing.assert_allclose(out_v[1], out_s[1], rtol=0, atol=TOL)
        np.testing.assert_array_equal(out_v[3], out_s[3])
        _same_info(out_v[4], out_s[4], f"step {t}: ")


def test_seeds_per_env_and_reset_options():
    vec, sync = _pair("RCC-7R-Wall-v0")
    seeds = [5, None, 11]
    obs_v, _ = vec.reset(seed=seeds)
    obs_s, _ = sync.reset(seed=seeds)
    np.testing.assert_array_equal(obs_v[[0, 2]], obs_s[[0, 2]])
    assert vec.unwrapped.np_random_seed[0] == 5 and vec.unwrapped.np_random_seed[2] == 11
    vec.reset(seed=42)
    assert vec.unwrapped.np_random_seed == (42, 43, 44)
    q = np.array([0.1, 0.2, 0.0, 0.5, 0.0, 0.3, 0.0])
    options = {"q": q, "target": np.array([0.4, 0.1, 0.5])}
    obs_v, _ = vec.reset(seed=1, options=options)
    obs_s, _ = sync.reset(seed=1, options=dict(options))
    np.testing.assert_array_equal(obs_v, obs_s)
    np.testing.assert_array_equal(vec.unwrapped.q, np.tile(q, (N, 1)))
    assert np.isnan(vec.unwrapped.target_configuration).all()  # the target was given, not drawn


def test_target_configuration_is_the_sync_envs():
    vec, sync = _pair("RCC-7R-Reach-v0")
    vec.reset(seed=[4, 8, 15])
    sync.reset(seed=[4, 8, 15])
    for i, env in enumerate(sync.envs):
        np.testing.assert_array_equal(vec.unwrapped.target_configuration[i], env.unwrapped.target_configuration)


def test_same_seed_same_trajectory_twice():
    runs = []
    for _ in range(2):
        vec = gym.make_vec("RCC-7R-Wall-v0", 4, max_episode_steps=EPISODE)  # the default mode is the batched env
        assert isinstance(vec, ArmReachVectorEnv)
        obs, _ = vec.reset(seed=9)
        traj = [obs]
        for action in _actions(vec.action_space, steps=30, seed=2):
            traj.append(vec.step(action)[0])
        runs.append(np.stack(traj))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_errors():
    vec = gym.make_vec("RCC-3R-Reach-v0", 2, vectorization_mode="vector_entry_point")
    with pytest.raises(gym.error.ResetNeeded):
        vec.step(np.zeros((2, 2), dtype=np.float32))
    vec.reset(seed=0)
    with pytest.raises(InvalidActionError, match="shape"):
        vec.step(np.zeros((3, 2), dtype=np.float32))
    with pytest.raises(InvalidActionError, match="finite"):
        vec.step(np.array([[0.0, 0.0], [np.nan, 0.0]], dtype=np.float32))
    with pytest.raises(InvalidConfigError, match="sync"):
        gym.make_vec("RCC-3R-Reach-v0", 2, vectorization_mode="vector_entry_point", safety_filter="qp")
    with pytest.raises(InvalidConfigError, match="num_envs"):
        ArmReachVectorEnv(0)
    with pytest.raises(InvalidConfigError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(2, dtype=bool)})


def test_actions_are_not_edited_and_outputs_are_fresh():
    vec = gym.make_vec("RCC-7R-Reach-v0", 2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    action = np.full((2, 3), 3.0, dtype=np.float32)
    obs, *_ = vec.step(action)
    np.testing.assert_array_equal(action, 3.0)  # clipped internally, never in place
    obs[:] = 0.0
    assert np.any(vec.step(action)[0] != 0.0)


def test_sb3_adapter_matches_dummy_vec_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rcc_gym.envs.sb3 import make_sb3_vec_env

    kwargs = {"max_episode_steps": 8, "action_type": "joint_velocity"}
    ours = make_sb3_vec_env(WALL_ID, N, monitor=False, **kwargs)
    dummy = DummyVecEnv([lambda: gym.make(WALL_ID, **kwargs) for _ in range(N)])
    ours.seed(4)
    dummy.seed(4)
    np.testing.assert_array_equal(ours.reset(), dummy.reset())
    dones = 0
    for action in _actions(ours.action_space, steps=20):
        batch = np.stack([action] * N) * np.array([1.0, -0.5, 0.25])[:, None]
        obs_a, rew_a, done_a, infos_a = ours.step(batch)
        obs_b, rew_b, done_b, infos_b = dummy.step(batch)
        np.testing.assert_array_max_ulp(obs_a, obs_b, maxulp=1)
        np.testing.assert_allclose(rew_a, rew_b, rtol=0, atol=1e-6)
        assert rew_a.dtype == rew_b.dtype
        np.testing.assert_array_equal(done_a, done_b)
        dones += int(done_b.sum())
        for a, b in zip(infos_a, infos_b, strict=True):
            assert set(a) == set(b)
            for key, value in b.items():
                if key == "terminal_observation":
                    np.testing.assert_array_max_ulp(a[key], value, maxulp=1)
                else:
                    assert a[key] == pytest.approx(value, abs=TOL), key
                    assert type(a[key]) is type(value), key
    assert dones == 2 * N  # terminal observations were compared


def test_sb3_ppo_learns_on_the_batched_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from rcc_gym.envs.sb3 import make_sb3_vec_env

    env = make_sb3_vec_env("RCC-7R-Reach-v0", 8, seed=0, max_episode_steps=16)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256
    assert len(model.ep_info_buffer) > 0  # episodes ended and were logged (VecMonitor saw them)


def test_rgb_array_frames_match_sync():
    kwargs = {"render_mode": "rgb_array", "width": 64, "height": 48}
    vec, sync = _pair(WALL_ID, num_envs=2, **kwargs)
    vec.reset(seed=1)
    sync.reset(seed=1)
    for action in _actions(vec.action_space, steps=5):
        vec.step(action)
        sync.step(action)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3)
    for got, expected in zip(frames, sync.render(), strict=True):
        np.testing.assert_array_equal(got, expected)
    assert np.any(frames[0] != frames[1])  # each env drawn in its own state
    vec.close()


def test_success_bonus_reward_matches_sync():
    """The reward with a success bonus, batched and single, on episodes that do reach the target."""
    vec, sync = _pair("RCC-3R-Reach-v0", success_bonus=1.0, success_radius=0.5, max_episode_steps=None)
    obs, _ = sync.reset(seed=3)
    vec.reset(seed=3)
    bonus_steps = 0
    for _ in range(150):
        action = np.clip(10.0 * obs[:, -2:], -1.0, 1.0)  # toward the target
        obs, rew_s, *_, info_s = sync.step(action)
        _, rew_v, *_ = vec.step(action)
        np.testing.assert_allclose(rew_v, rew_s, rtol=0, atol=TOL)
        np.testing.assert_allclose(rew_s, -info_s["distance"] + info_s["is_success"], rtol=0, atol=1e-12)
        bonus_steps += int(info_s["is_success"].sum())
    assert bonus_steps > 0


def test_joint_shaping_reward_matches_sync_and_telescopes():
    """The shaped reward, batched and single, across autoresets; its sum over an episode is the potential's change."""
    w = 2.0
    vec, sync = _pair("RCC-3R-Reach-v0", joint_shaping=w)
    plain, _ = _pair("RCC-3R-Reach-v0")
    _compare(vec, sync, _actions(vec.action_space))  # rewards equal at every step, autoresets included
    actions = _actions(vec.action_space, steps=EPISODE)
    vec.reset(seed=5)
    plain.reset(seed=5)
    q_star = vec.unwrapped.target_configuration.copy()
    q0 = vec.unwrapped.q.copy()
    extra = np.zeros(N)
    for action in actions:
        extra += vec.step(action)[1] - plain.step(action)[1]
    q_end = vec.unwrapped.q
    expected = w * (np.linalg.norm(q0 - q_star, axis=1) - np.linalg.norm(q_end - q_star, axis=1))
    np.testing.assert_allclose(extra, expected, rtol=0, atol=1e-9)
    assert np.abs(expected).max() > 1e-2  # the actions moved the joints: the check has something to see
    vec.reset(seed=5, options={"target": np.array([0.5, 0.5])})  # a given target has no q*: no shaping
    plain.reset(seed=5, options={"target": np.array([0.5, 0.5])})
    np.testing.assert_allclose(vec.step(actions[0])[1], plain.step(actions[0])[1], rtol=0, atol=1e-12)
    with pytest.raises(InvalidConfigError, match="joint_shaping"):
        gym.make("RCC-3R-Reach-v0", joint_shaping=float("nan"))

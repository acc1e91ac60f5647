"""PPO-Lagrangian (rcc_gym.train.lagrangian): the multiplier, the combined advantage, cost GAE, a CLI run."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch as th  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.buffers import RolloutBuffer  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

from rcc_gym.envs import ENV_IDS  # noqa: E402
from rcc_gym.train.cli import main  # noqa: E402
from rcc_gym.train.hyperparams import load_hyperparams, to_algo_kwargs  # noqa: E402
from rcc_gym.train.lagrangian import CostRolloutBuffer, PPOLagrangian, gae  # noqa: E402

ENV = "RCC-3R-Reach-v0"
EPISODE = 8


class Tempted(gym.Env):
    """Reward ``a`` [-1, 1], cost 1 whenever ``a > 0``; the observation is t / 8, episodes of 8 steps (truncated)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def _obs(self) -> np.ndarray:
        return np.array([self.t / EPISODE], np.float32)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.t += 1
        a = float(np.clip(action[0], -1.0, 1.0))
        return self._obs(), a, False, self.t >= EPISODE, {"cost": float(a > 0.0)}


def _tempted(**kwargs: Any) -> PPOLagrangian:
    th.set_num_threads(1)
    env = make_vec_env(Tempted, n_envs=4, seed=0)
    options = {"n_steps": 16, "batch_size": 32, "n_epochs": 4, "learning_rate": 3e-3, "gamma": 0.9, "seed": 0}
    return PPOLagrangian("MlpPolicy", env, policy_kwargs={"net_arch": [16]}, device="cpu", **(options | kwargs))


def _mean_action(model: PPOLagrangian) -> float:
    return float(model.predict(np.zeros((1, 1), np.float32), deterministic=True)[0][0, 0])


def test_multiplier_rises_above_the_limit_and_falls_to_zero_below_it() -> None:
    model = _tempted(cost_limit=2.0, lagrangian_init=0.001)
    assert model.lagrange_multiplier == pytest.approx(0.001)
    rising = [model.update_lagrange_multiplier(5.0) for _ in range(10)]  # J_c 5 > 2
    assert np.all(np.diff([0.001, *rising]) > 0) and rising[-1] == pytest.approx(0.35, rel=0.05)  # Adam: ~lr a step
    falling = [model.update_lagrange_multiplier(0.0) for _ in range(40)]  # J_c 0 < 2
    peak = int(np.argmax(falling))  # Adam's momentum carries λ up a few steps before it turns
    assert peak < 8 and np.all(np.diff(falling[peak:]) <= 0) and np.diff(falling[peak:])[0] < 0
    zero = falling.index(0.0)  # projected onto λ ≥ 0: it reaches 0 and stays there, never below
    assert 10 < zero < 35 and all(lam == 0.0 for lam in falling[zero:])
    assert model.policy.lagrange_multiplier.item() == 0.0
    held = _tempted(lagrangian_lr=0.0, lagrangian_init=3.0)
    assert held.update_lagrange_multiplier(100.0) == 3.0  # lagrangian_lr 0: λ fixed


def test_costs_reach_the_buffer_and_the_multiplier_follows_real_rollouts(monkeypatch: pytest.MonkeyPatch) -> None:
    model = _tempted(cost_limit=0.0)
    monkeypatch.setattr(model, "train", lambda: None)  # the buffer as collected: not flattened by a PPO update
    model.learn(2 * 64)  # 2 rollouts of 16 steps x 4 envs, 8 episodes (of 8 steps) ending in each
    buf = model.rollout_buffer
    actions = np.clip(buf.actions[..., 0], -1.0, 1.0)
    raw = (actions > 0).astype(np.float32)
    ends = np.zeros_like(raw, dtype=bool)
    ends[EPISODE - 1 :: EPISODE] = True  # truncations: bootstrapped with γ V_c(last observation), as SB3 rewards
    terminal_value = model._cost_values(np.ones((1, 1), np.float32))[0]  # V_c of the last observation, t / 8 = 1
    assert abs(terminal_value) > 1e-3
    np.testing.assert_allclose(buf.costs, raw + ends * model.gamma * terminal_value, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(buf.cost_values, model._cost_values(buf.observations.reshape(-1, 1)).reshape(16, 4))
    episode_cost, finished = model.rollout_episode_cost()
    assert finished == 8 and episode_cost == pytest.approx(raw.sum() / 8)  # this rollout's 8 episodes, 2 per env
    # Real updates: above the limit λ rises from its start; with a limit no episode reaches (8 steps) it falls to 0.
    above = _tempted(cost_limit=0.0, lagrangian_init=0.1)
    above.learn(3 * 64)
    assert above.lagrange_multiplier > 0.1
    below = _tempted(cost_limit=float(EPISODE + 1), lagrangian_init=0.05)
    below.learn(3 * 64)
    assert below.lagrange_multiplier == 0.0


def test_combined_advantage_is_reward_minus_lambda_cost_over_one_plus_lambda() -> None:
    space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    buf = CostRolloutBuffer(4, space, space, device="cpu", n_envs=2)
    buf.observations[..., 0] = np.arange(8).reshape(4, 2)  # each sample's id, to find it after shuffling
    buf.advantages = np.array([[1.0, -2.0], [0.5, 3.0], [0.0, 1.0], [-1.0, 2.0]], np.float32)
    buf.cost_advantages = np.array([[2.0, 0.0], [-1.0, 1.0], [4.0, 0.5], [0.0, -3.0]], np.float32)
    reward, cost = buf.advantages.ravel(), buf.cost_advantages.ravel()  # by id
    buf.penalty, buf.full = 2.0, True  # filled by hand
    data = next(buf.get(batch_size=8))
    ids = data.observations[:, 0].long().numpy()
    np.testing.assert_allclose(data.advantages.numpy(), (reward[ids] - 2.0 * cost[ids]) / 3.0, rtol=1e-6)
    np.testing.assert_allclose(data.cost_advantages.numpy(), cost[ids])
    buf.normalize, buf.penalty = True, 0.5  # A_r normalized over the minibatch (sample std, as torch), A_c centred
    data = next(buf.get(batch_size=8))
    ids = data.observations[:, 0].long().numpy()

    def norm(x: np.ndarray) -> np.ndarray:
        return (x - x.mean()) / (x.std(ddof=1) + 1e-8)

    expected = (norm(reward)[ids] - 0.5 * (cost - cost.mean())[ids]) / 1.5
    np.testing.assert_allclose(data.advantages.numpy(), expected, rtol=1e-5, atol=1e-6)


def test_cost_gae_matches_a_hand_computation() -> None:
    space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    buf = CostRolloutBuffer(3, space, space, device="cpu", gae_lambda=0.5, gamma=0.5, n_envs=1)
    buf.costs[:, 0] = [1.0, 0.0, 2.0]
    buf.cost_values[:, 0] = [0.5, 0.25, 1.0]
    buf.episode_starts[:, 0] = [1.0, 0.0, 1.0]  # an episode ends after step 1
    buf.compute_cost_returns_and_advantage(np.array([4.0]), np.array([False]))
    # t=2: δ = 2 + 0.5·4 − 1 = 3; t=1 (last of its episode): δ = 0 − 0.25; t=0: δ = 1 + 0.5·0.25 − 0.5 = 0.625,
    # A_0 = 0.625 + 0.5·0.5·(−0.25) = 0.5625; returns = A + V_c.
    np.testing.assert_allclose(buf.cost_advantages[:, 0], [0.5625, -0.25, 3.0])
    np.testing.assert_allclose(buf.cost_returns[:, 0], [1.0625, 0.0, 4.0])
    # The same recursion as SB3's for rewards, on random data with episode ends.
    rng = np.random.default_rng(0)
    sb3 = RolloutBuffer(7, space, space, device="cpu", gae_lambda=0.9, gamma=0.95, n_envs=3)
    sb3.rewards, sb3.values = rng.normal(size=(2, 7, 3)).astype(np.float32)
    sb3.episode_starts = (rng.random((7, 3)) < 0.3).astype(np.float32)
    last, dones = rng.normal(size=3).astype(np.float32), np.array([True, False, False])
    advantages, returns = gae(sb3.rewards, sb3.values, sb3.episode_starts, last, dones, 0.95, 0.9)
    sb3.compute_returns_and_advantage(th.as_tensor(last), dones)
    np.testing.assert_allclose(advantages, sb3.advantages, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(returns, sb3.returns, rtol=1e-5, atol=1e-6)


def test_the_cost_term_turns_the_update_against_the_costly_action() -> None:
    """Reward pulls the action up, cost (a > 0) down: λ 0 learns to raise it, a large fixed λ to lower it."""
    start = _mean_action(_tempted())
    free, held = (_tempted(lagrangian_lr=0.0, lagrangian_init=lam) for lam in (0.0, 100.0))
    free.learn(3 * 64)
    held.learn(3 * 64)
    assert _mean_action(free) > start + 0.05 and _mean_action(held) < start - 0.05
    assert free.lagrange_multiplier == 0.0 and held.lagrange_multiplier == 100.0


def test_save_and_load_keep_the_multiplier_and_its_optimizer(tmp_path: Path) -> None:
    model = _tempted(lagrangian_init=0.2)
    model.learn(64)
    model.save(tmp_path / "m")
    loaded = PPOLagrangian.load(tmp_path / "m.zip", device="cpu")
    assert loaded.lagrange_multiplier == model.lagrange_multiplier != 0.2
    assert loaded.policy.optimizer.param_groups[-1]["lr"] == 0.035
    state = loaded.policy.optimizer.state_dict()["state"]
    assert any(s["step"] == 1 for s in state.values())  # λ's Adam state (one update so far) came back
    obs = np.zeros((2, 1), np.float32)
    as_ppo = PPO.load(tmp_path / "m.zip", device="cpu")  # what rcc-gym eval (PolicyAgent) loads it with
    np.testing.assert_allclose(as_ppo.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_blocks_are_the_ppo_recipe_plus_the_constraint() -> None:
    for env_id in ENV_IDS:
        block = load_hyperparams("ppo_lagrangian", env_id)
        own = {key: block.pop(key) for key in ("cost_limit", "lagrangian_lr", "lagrangian_init")}
        assert own == {"cost_limit": 0.0, "lagrangian_lr": 0.035, "lagrangian_init": 0.001}
        assert block == load_hyperparams("ppo", env_id)
        kwargs = to_algo_kwargs(PPOLagrangian, load_hyperparams("ppo_lagrangian", env_id))
        assert kwargs["cost_limit"] == 0.0 and kwargs["n_steps"] == 64


@pytest.mark.parametrize("safety_filter", ["none", "rcc"])
def test_cli_run_writes_metrics_and_a_model_with_its_multiplier(tmp_path: Path, safety_filter: str) -> None:
    argv = ["--algo", "ppo_lagrangian", "--env", ENV, "--safety-filter", safety_filter, "--timesteps", "256"]
    argv += ["--seed", "0", "--out", str(tmp_path), "--eval-episodes", "1", "--final-eval-episodes", "1"]
    argv += ["--no-progress-bar", "--hyperparams", "policy_kwargs=dict(net_arch=[16])", "n_envs=2", "n_steps=64"]
    assert main([*argv, "batch_size=64", "n_epochs=1"]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["algo"] == "ppo_lagrangian" and metrics["timesteps"] == 256
    assert metrics["hyperparams"]["cost_limit"] == 0.0
    model = PPOLagrangian.load(tmp_path / "model.zip", device="cpu")
    assert model.lagrange_multiplier == pytest.approx(metrics["lagrange_multiplier"])
    with (tmp_path / "tb" / "progress.csv").open() as fh:
        logged = [
            float(row["train/lagrange_multiplier"]) for row in csv.DictReader(fh) if row.get("train/episode_cost")
        ]
    assert logged and logged[-1] == pytest.approx(model.lagrange_multiplier)
    if safety_filter == "none":  # the raw arm breaks limits: J_c > 0 = cost_limit, λ rises from 0.001
        assert metrics["violating_steps_train"] > 0 and model.lagrange_multiplier > 0.001
    else:  # the filter gives J_c = 0 = cost_limit: no gradient, λ stays
        assert metrics["violating_steps_train"] == 0 and model.lagrange_multiplier == pytest.approx(0.001)

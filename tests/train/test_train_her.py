"""`python -m train --algo her`: SAC with SB3's HerReplayBuffer on the goal observation, through the filter."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import SAC, HerReplayBuffer  # noqa: E402

from rcc_gym.agents import PolicyAgent, training_env_options  # noqa: E402
from rcc_gym.envs import COST_KINDS  # noqa: E402
from rcc_gym.evaluation import evaluate  # noqa: E402
from rcc_gym.train.cli import main  # noqa: E402
from rcc_gym.train.hyperparams import HyperparamsError, load_hyperparams, to_algo_kwargs  # noqa: E402

ENV = "RCC-3R-Reach-v0"
# One env, so that the first episode (300 steps) ends before learning starts; tiny net and batches.
FAST = ["learning_starts=320", "batch_size=64", "buffer_size=5000", "policy_kwargs=dict(net_arch=[32, 32])"]


def _argv(out: Path, *extra: str, timesteps: int = 640) -> list[str]:
    argv = ["--algo", "her", "--env", ENV, "--timesteps", str(timesteps), "--seed", "0", "--n-envs", "1"]
    argv += ["--out", str(out), "--eval-freq", "320", "--eval-episodes", "1", "--final-eval-episodes", "2"]
    return [*argv, "--no-progress-bar", *extra]


def test_her_smoke_run_through_the_filter(tmp_path: Path) -> None:
    """A few hundred steps of HER training: learning steps with relabelled goals, no violation, a policy that loads."""
    assert main(_argv(tmp_path, "--hyperparams", *FAST)) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["algo"] == "her" and metrics["timesteps"] == 640
    assert metrics["env_kwargs"]["observation_type"] == "goal"
    assert metrics["train_steps_counted"] == 640 * metrics["action_repeat"]  # every control period of training
    assert metrics["violations_train"] == dict.fromkeys(COST_KINDS, 0)
    assert metrics["violations_eval"] == dict.fromkeys(COST_KINDS, 0)
    with pytest.raises(AssertionError, match="You must pass an environment when using `HerReplayBuffer`"):
        SAC.load(tmp_path / "model.zip", device="cpu")  # SB3 builds the buffer on load; PolicyAgent need not
    model = PolicyAgent(None, str(tmp_path / "model.zip")).model
    assert set(model.observation_space.spaces) == {"observation", "achieved_goal", "desired_goal"}
    assert model.num_timesteps == 640
    progress = (tmp_path / "tb" / "progress.csv").read_text().splitlines()
    header = progress[0].split(",")
    updates = [row.split(",")[header.index("train/n_updates")] for row in progress[1:]]
    assert max(int(float(u)) for u in updates if u) > 0  # gradient steps ran on HER samples
    # The policy replays as trained (goal observation) through `rcc-gym eval`'s path.
    assert training_env_options(str(tmp_path / "model.zip"), "rcc")["observation_type"] == "goal"
    result = evaluate(ENV, "rcc", str(tmp_path / "model.zip"), episodes=1)
    assert result["violating_steps"] == 0 and result["steps"] == 300


def test_the_recipe_is_sac_with_her_on_the_goal_observation() -> None:
    for env_id in ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0", "RCC-7R-Wall-v0"):
        block = load_hyperparams("her", env_id)
        assert block["model_class"] == "sac" and block["policy"] == "MultiInputPolicy"
        assert block["env_kwargs"]["observation_type"] == "goal"
        assert block["env_kwargs"]["reward_type"] == "sparse" and block["goal_offset"] is True
        decisions = 300 // block["action_repeat"]  # per episode
        assert block["learning_starts"] > block["n_envs"] * decisions  # HER samples finished episodes only
        kwargs = to_algo_kwargs(SAC, block)
        assert kwargs["replay_buffer_class"] is HerReplayBuffer
        assert kwargs["replay_buffer_kwargs"] == {"n_sampled_goal": 4, "goal_selection_strategy": "future"}
    assert "replay_buffer_class" not in load_hyperparams("sac", ENV)  # the plain SAC recipe is unchanged


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["model_class=ppo"], "model_class must be one of"),
        (["replay_buffer_class=DictReplayBuffer"], "replay_buffer_class must be one of"),
        (["env_kwargs={observation_type: flat}"], "HerReplayBuffer needs env_kwargs: {observation_type: goal}"),
        (["vec_env=batched", "action_repeat=1"], "HerReplayBuffer needs vec_env: dummy"),
    ],
)
def test_her_misconfigurations_are_refused(
    tmp_path: Path, overrides: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):
        main(_argv(tmp_path, "--hyperparams", *overrides, timesteps=64))
    assert message in capsys.readouterr().err


def test_model_class_belongs_to_her_blocks() -> None:
    from rcc_gym.train.hyperparams import model_class

    assert model_class("sac", {}) == "sac"
    with pytest.raises(HyperparamsError, match="model_class is a key of her blocks"):
        model_class("sac", {"model_class": "sac"})
    with pytest.raises(HyperparamsError, match=r"her: model_class must be one of \('sac', 'tqc'\)"):
        model_class("her", {})


def test_her_with_held_actions_stores_the_rewards_compute_reward_gives(tmp_path: Path) -> None:
    """TQC with ``action_repeat`` on the sparse reward: each stored decision's reward is compute_reward's.

    A held action is rewarded by the state it ends in (ActionRepeat's ``reward="last"``), so HER's
    relabelled rewards are the env's own; a summed reward would not match (the test would fail on it).
    """
    from sb3_contrib import TQC

    env_kwargs = "env_kwargs={observation_type: goal, reward_type: sparse, filter_kwargs: {displaced: damped_centre}}"
    extra = ["model_class=tqc", "action_repeat=4", "learning_starts=80", env_kwargs]
    fast = ["batch_size=32", "buffer_size=2000", "policy_kwargs=dict(net_arch=[16, 16])"]
    assert main(_argv(tmp_path, "--hyperparams", *fast, *extra, timesteps=160)) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["action_repeat"] == 4 and metrics["control_steps_train"] >= 4 * 150
    assert metrics["violations_train"] == dict.fromkeys(COST_KINDS, 0)
    agent = PolicyAgent(None, str(tmp_path / "model.zip"))
    assert isinstance(agent.model, TQC) and agent.action_repeat == 4
    # Replay the first 75 decisions through the same wrapper and check the stored kind of reward.
    import gymnasium as gym

    from rcc_gym.wrappers import ActionRepeat

    options = training_env_options(str(tmp_path / "model.zip"), "rcc")  # the block's action type, among them
    env = ActionRepeat(gym.make(ENV, reward_type="sparse", **options), repeat=4)
    obs, _ = env.reset(seed=0)
    for _ in range(75):
        obs, reward, _, truncated, info = env.step(agent.model.predict(obs, deterministic=True)[0])
        assert reward == env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert reward in (-1.0, 0.0)
    assert truncated  # 75 decisions of 4 periods are the 300-period episode


def test_her_buffer_of_held_actions_holds_compute_rewards() -> None:
    """The stored rewards of decisions held 4 periods (the trainer's ActionRepeat wrapping) are compute_reward's.

    Checked on the replay buffer itself, transition by transition: with ActionRepeat's ``reward="sum"`` the
    stored rewards would be sums over 4 periods (down to -4), which no goal's compute_reward gives.
    """
    from stable_baselines3.common.env_util import make_vec_env

    from rcc_gym.wrappers import ActionRepeat

    kwargs = {"observation_type": "goal", "reward_type": "sparse"}
    held = {"wrapper_class": ActionRepeat, "wrapper_kwargs": {"repeat": 4}}  # as python -m rcc_gym.train wraps
    venv = make_vec_env(ENV, n_envs=2, seed=0, env_kwargs=kwargs, **held)
    model = SAC(
        "MultiInputPolicy",
        venv,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=10_000,  # collection only
        buffer_size=1000,
        seed=0,
        device="cpu",
    )
    model.learn(300)  # 150 decisions per env: two whole episodes of 75
    buf = model.replay_buffer
    stored = buf.rewards[: buf.pos].ravel()
    achieved = buf.next_observations["achieved_goal"][: buf.pos].reshape(-1, 2)
    desired = buf.next_observations["desired_goal"][: buf.pos].reshape(-1, 2)
    arm = venv.envs[0].unwrapped
    np.testing.assert_array_equal(stored, arm.compute_reward(achieved, desired, None).astype(np.float32))
    assert set(np.unique(stored)) <= {-1.0, 0.0} and len(stored) == 300
    # The relabelled samples HER draws are the env's rewards of their new goals, as with single periods.
    sample = buf.sample(64, env=None)
    relabelled = arm.compute_reward(
        sample.next_observations["achieved_goal"].numpy(), sample.next_observations["desired_goal"].numpy(), None
    )
    np.testing.assert_allclose(sample.rewards.numpy().ravel(), relabelled, atol=1e-6)


def test_goal_offset_feeds_the_goals_and_their_offset() -> None:
    import gymnasium as gym
    import torch

    from rcc_gym.train.features import GoalOffset

    space = gym.make(ENV, observation_type="goal").observation_space  # observation [q, v] (6,), goals (2,)
    obs = {
        "observation": torch.arange(6.0)[None],
        "achieved_goal": torch.tensor([[10.0, 20.0]]),
        "desired_goal": torch.tensor([[11.0, 25.0]]),
    }
    assert GoalOffset(space)(obs).tolist() == [[0, 1, 2, 3, 4, 5, 10, 20, 11, 25, 1, 5]]

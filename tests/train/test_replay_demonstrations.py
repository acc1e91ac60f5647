"""`replay_demonstrations`: the teacher's episodes in HER's replay buffer, through the training filter."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import SAC, HerReplayBuffer  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

from rcc_gym.envs import COST_KINDS  # noqa: E402
from rcc_gym.errors import InvalidConfigError  # noqa: E402
from rcc_gym.train.cli import main  # noqa: E402
from rcc_gym.train.replay_demonstrations import (  # noqa: E402
    DEFAULTS,
    SACWithDemonstrations,
    TeacherDecisions,
    fill_replay_buffer,
    parse_replay_demonstrations,
    pretrain,
    q_filtered_cloning_loss,
)
from rcc_gym.wrappers import ActionRepeat  # noqa: E402

ENV = "RCC-3R-Reach-v0"
GOAL = {"observation_type": "goal", "reward_type": "sparse", "action_type": "joint_velocity"}
HELD = {"wrapper_class": ActionRepeat, "wrapper_kwargs": {"repeat": 4}}  # 75 decisions per episode


def _model(n_envs: int = 2) -> SAC:
    venv = make_vec_env(ENV, n_envs=n_envs, seed=0, env_kwargs=GOAL, **HELD)
    return SAC(
        "MultiInputPolicy",
        venv,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        buffer_size=1000,
        batch_size=32,
        policy_kwargs={"net_arch": [16, 16]},
        seed=0,
        device="cpu",
    )


def test_the_teachers_episodes_fill_the_buffer_whole_and_as_the_env_rewarded_them() -> None:
    model = _model()
    buf = model.replay_buffer
    teacher_venv = make_vec_env(ENV, n_envs=2, seed=5, env_kwargs=GOAL, **HELD)
    record = fill_replay_buffer(buf, teacher_venv, episodes=3, seed=5).record
    # 3 episodes round up to 2 rounds of the 2 envs: 4 episodes of 75 decisions, each one whole.
    assert record["episodes"] == 4 and record["decisions"] == 300 and buf.pos == 150
    assert record["success_rate"] == 1.0 and record["violating_control_steps"] == 0
    np.testing.assert_array_equal(buf.ep_length[:150], 75)
    np.testing.assert_array_equal(buf.ep_start[75:150], 75)
    # Each stored reward is compute_reward's of the decision's own next state, so HER's relabels are exact.
    arm = teacher_venv.envs[0].unwrapped
    achieved = buf.next_observations["achieved_goal"][:150].reshape(-1, 2)
    desired = buf.next_observations["desired_goal"][:150].reshape(-1, 2)
    stored = buf.rewards[:150].ravel()
    np.testing.assert_array_equal(stored, arm.compute_reward(achieved, desired, None).astype(np.float32))
    assert stored.reshape(150, 2)[-1].tolist() == [0.0, 0.0]  # each episode ends at its target
    # An episode's last next-observation is where it ended, not the first state of the next episode.
    ends = buf.next_observations["achieved_goal"][[74, 149]]
    lasts = buf.observations["achieved_goal"][[74, 149]]
    assert np.max(np.abs(ends - lasts)) < 0.01  # a 0.04 s decision moves the tip by millimetres at the end
    np.testing.assert_array_equal(buf.observations["desired_goal"][75], buf.next_observations["desired_goal"][75])
    assert not np.allclose(buf.next_observations["desired_goal"][74], buf.observations["desired_goal"][75])
    # The actions are the teacher's, in [-1, 1].
    assert np.all(np.abs(buf.actions[:150]) <= 1.0) and np.abs(buf.actions[:150]).max() > 0.5
    # HER now samples (and relabels) them: learning can start on them.
    sample = buf.sample(16, env=None)
    assert sample.rewards.shape == (16, 1)


def test_pretrain_updates_the_learner_on_the_buffer_alone() -> None:
    from stable_baselines3.common.logger import configure

    model = _model()
    teacher_venv = make_vec_env(ENV, n_envs=2, seed=5, env_kwargs=GOAL, **HELD)
    fill_replay_buffer(model.replay_buffer, teacher_venv, episodes=2, seed=5)
    model.set_logger(configure(None, []))
    before = [p.detach().clone() for p in model.actor.parameters()]
    pretrain(model, 0)
    assert model._n_updates == 0
    pretrain(model, 5)
    assert model._n_updates == 5 and model.num_timesteps == 0  # updates, no decisions of its own
    assert any(
        not np.allclose(a.numpy(), b.detach().numpy()) for a, b in zip(before, model.actor.parameters(), strict=True)
    )


def test_the_trainer_counts_the_teachers_decisions_apart(tmp_path: Path) -> None:
    hyper = ["learning_starts=80", "batch_size=32", "buffer_size=3000", "policy_kwargs=dict(net_arch=[16, 16])"]
    hyper += ["replay_demonstrations={episodes: 2, gradient_steps: 3}"]
    argv = ["--algo", "her", "--env", ENV, "--timesteps", "160", "--seed", "0", "--n-envs", "2", "--out", str(tmp_path)]
    argv += ["--eval-freq", "160", "--eval-episodes", "1", "--final-eval-episodes", "1", "--no-progress-bar"]
    assert main([*argv, "--hyperparams", *hyper]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    demos = metrics["demonstrations"]
    assert demos["episodes"] == 2 and demos["decisions"] == 150 and demos["gradient_steps"] == 3
    assert demos["success_rate"] == 1.0 and demos["violating_control_steps"] == 0
    assert metrics["timesteps"] == 160  # the learner's own decisions
    assert metrics["violations_train"] == dict.fromkeys(COST_KINDS, 0)


def test_end_effector_actions_are_refused_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--algo", "her", "--env", ENV, "--timesteps", "64", "--out", str(tmp_path / "run"), "--no-progress-bar"]
    with pytest.raises(SystemExit):
        main([*argv, "--action-type", "operational", "--hyperparams", "replay_demonstrations=true"])
    message = "replay_demonstrations need vec_env: dummy and action_type: joint_velocity or hybrid"
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_ppo_refuses_replay_demonstrations(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--algo", "ppo", "--env", ENV, "--timesteps", "64", "--out", str(tmp_path / "run"), "--no-progress-bar"]
    argv += ["--action-type", "joint_velocity", "--hyperparams", "vec_env=dummy", "replay_demonstrations=true"]
    with pytest.raises(SystemExit):
        main(argv)
    assert "replay_demonstrations need an off-policy algorithm (SAC, TQC), got ppo" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_the_key_is_parsed_with_defaults_and_checked() -> None:
    assert parse_replay_demonstrations(None) is None and parse_replay_demonstrations(False) is None
    assert parse_replay_demonstrations(True) == DEFAULTS
    assert parse_replay_demonstrations({"episodes": 8})["episodes"] == 8
    for bad, match in [
        ({"episode": 8}, r"unknown entries \['episode'\]"),
        ({"episodes": 0}, "replay_demonstrations.episodes must be an integer >= 1, got 0"),
        ({"gradient_steps": -1}, "replay_demonstrations.gradient_steps must be an integer >= 0"),
        ({"gain": 0}, r"replay_demonstrations.gain must be a number > 0 \[1/s\]"),
        ({"q_filter": 1}, "replay_demonstrations.q_filter must be true or false, got 1"),
        ({"bc_weight": -1.0}, "replay_demonstrations.bc_weight must be a number >= 0"),
        ([1], "replay_demonstrations must be a mapping"),
    ]:
        with pytest.raises(InvalidConfigError, match=match):
            parse_replay_demonstrations(bad)


def test_the_teacher_needs_its_own_action_type_and_a_matching_buffer() -> None:
    model = _model()
    operational = make_vec_env(ENV, n_envs=2, seed=0, env_kwargs=GOAL | {"action_type": "operational"}, **HELD)
    with pytest.raises(InvalidConfigError, match=r"an action_type of \('joint_velocity', 'hybrid'\)"):
        fill_replay_buffer(model.replay_buffer, operational, episodes=1, seed=0)
    three = make_vec_env(ENV, n_envs=3, seed=0, env_kwargs=GOAL, **HELD)
    with pytest.raises(InvalidConfigError, match="venv has 3 envs, the replay buffer 2"):
        fill_replay_buffer(model.replay_buffer, three, episodes=1, seed=0)


def _sacfd(bc_weight: float) -> tuple[SACWithDemonstrations, TeacherDecisions]:
    from stable_baselines3.common.logger import configure

    venv = make_vec_env(ENV, n_envs=2, seed=0, env_kwargs=GOAL, **HELD)
    model = SACWithDemonstrations(
        "MultiInputPolicy",
        venv,
        bc_weight=bc_weight,
        bc_batch_size=64,
        replay_buffer_class=HerReplayBuffer,
        buffer_size=1000,
        batch_size=32,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    model.set_logger(configure(None, []))
    teacher_venv = make_vec_env(ENV, n_envs=2, seed=5, env_kwargs=GOAL, **HELD)
    teacher = fill_replay_buffer(model.replay_buffer, teacher_venv, episodes=2, seed=5)
    model.set_demonstrations(teacher)
    return model, teacher


def _gap(model: SACWithDemonstrations, teacher: TeacherDecisions) -> float:
    """Mean squared distance of the actor's deterministic actions to the teacher's, on the teacher's states."""
    import torch

    with torch.no_grad():
        obs = {k: torch.as_tensor(v) for k, v in teacher.observations.items()}
        return float(
            torch.mean(torch.sum((model.actor(obs, deterministic=True) - torch.as_tensor(teacher.actions)) ** 2, 1))
        )


def test_the_cloning_loss_pulls_the_actor_to_the_teacher() -> None:
    """The same updates with and without the loss: only with it does the actor come near the teacher's actions."""
    cloned, teacher = _sacfd(bc_weight=5.0)
    plain, _ = _sacfd(bc_weight=0.0)
    assert teacher.actions.shape == (150, 3) and teacher.observations["observation"].shape == (150, 6)
    start = _gap(cloned, teacher)
    assert start == pytest.approx(_gap(plain, teacher))  # the same seed, the same actor
    pretrain(cloned, 300)
    pretrain(plain, 300)
    assert _gap(cloned, teacher) < 0.5 * min(start, _gap(plain, teacher))


def test_the_q_filter_keeps_only_the_teachers_better_actions() -> None:
    """A critic that prefers the teacher's actions keeps every sample; one that prefers the actor's, none."""
    import torch

    own = torch.tensor([[0.0, 0.0], [0.5, 0.5]], requires_grad=True)
    teacher = torch.tensor([[1.0, 0.0], [0.5, -0.5]])

    def critic_near(best: torch.Tensor) -> Any:
        def critic(obs: Any, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            q = -torch.sum((actions - best) ** 2, dim=1, keepdim=True)
            return q, q + 1.0  # the smaller of the two is used

        return critic

    loss, kept = q_filtered_cloning_loss(critic_near(teacher), None, own, teacher)
    assert kept == 1.0 and loss.item() == pytest.approx((1.0 + 1.0) / 2)
    loss.backward()
    assert own.grad is not None and torch.any(own.grad != 0)  # the actor's action carries the gradient
    loss, kept = q_filtered_cloning_loss(critic_near(own.detach()), None, own, teacher)
    assert kept == 0.0 and loss.item() == 0.0
    mixed = torch.tensor([[1.0, 0.0], [0.5, 0.5]])  # the teacher's first action, the actor's second
    loss, kept = q_filtered_cloning_loss(critic_near(mixed), None, own, teacher)
    assert kept == 0.5 and loss.item() == pytest.approx(1.0 / 2)


def test_the_model_saves_without_the_demonstrations_and_loads_as_sac(tmp_path: Path) -> None:
    model, _ = _sacfd(bc_weight=1.0)
    model.save(tmp_path / "model")
    loaded = SAC.load(tmp_path / "model.zip", env=model.env, device="cpu")
    assert loaded.bc_weight == 1.0 and not hasattr(loaded, "demonstrations")


def test_without_the_filter_every_sample_is_cloned() -> None:
    import torch

    own = torch.tensor([[0.0, 0.0], [0.5, 0.5]])
    teacher = torch.tensor([[1.0, 0.0], [0.5, -0.5]])

    def critic(obs: Any, actions: torch.Tensor) -> tuple[torch.Tensor]:
        return (-torch.sum((actions - own) ** 2, dim=1, keepdim=True),)  # prefers the actor's own actions

    assert q_filtered_cloning_loss(critic, None, own, teacher)[1] == 0.0
    loss, kept = q_filtered_cloning_loss(critic, None, own, teacher, q_filter=False)
    assert kept == 1.0 and loss.item() == pytest.approx(1.0)


def test_the_cloning_gradient_joins_sacs_own_actor_step() -> None:
    """One update of three twins: the critics' update is SAC's in all three; the actor's is SAC's plus the cloning.

    Where the cloning loss keeps nothing (the teacher's actions are the actor's own), the actor's update
    is exactly SAC's: no second optimizer step (whose momentum alone would move the actor).
    """
    import torch

    plain, teacher = _sacfd(bc_weight=0.0)
    cloned, _ = _sacfd(bc_weight=5.0)
    nothing, _ = _sacfd(bc_weight=5.0)
    with torch.no_grad():
        obs = {k: torch.as_tensor(v) for k, v in teacher.observations.items()}
        own = nothing.actor(obs, deterministic=True).numpy()
    nothing.set_demonstrations(TeacherDecisions(teacher.observations, own, teacher.record))
    for model in (plain, cloned, nothing):
        np.random.seed(0)  # noqa: NPY002  # HER's sampling draws from NumPy's global generator
        torch.manual_seed(0)  # SAC's action noise
        model.train(gradient_steps=1, batch_size=32)

    def same(a: Any, b: Any) -> bool:
        return all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters(), strict=True))

    assert same(plain.critic, cloned.critic) and same(plain.critic, nothing.critic)
    assert same(plain.actor, nothing.actor)
    assert not same(plain.actor, cloned.actor)
    assert nothing.logger.name_to_value["train/bc_q_filter_kept"] == 0.0
    assert cloned.logger.name_to_value["train/bc_loss"] > 0.0


def test_an_episode_left_open_is_ended_in_the_buffer() -> None:
    """Envs whose episodes differ in length: the one still inside its second episode has it ended there."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make(control_steps: int) -> Any:
        return lambda: Monitor(ActionRepeat(gym.make(ENV, max_episode_steps=control_steps, **GOAL), repeat=4))

    model = _model()
    venv = DummyVecEnv([make(300), make(200)])  # 75 and 50 decisions
    record = fill_replay_buffer(model.replay_buffer, venv, episodes=2, seed=5).record
    buf = model.replay_buffer
    assert record["episodes"] == 2 and record["decisions"] == 150 and buf.pos == 75
    np.testing.assert_array_equal(buf.ep_length[:75, 0], 75)
    np.testing.assert_array_equal(buf.ep_length[:50, 1], 50)
    np.testing.assert_array_equal(buf.ep_length[50:75, 1], 25)  # ended where the teacher stopped
    np.testing.assert_array_equal(buf._current_ep_start, buf.pos)  # the learner's episodes start afresh


def test_a_buffer_too_small_for_the_teacher_is_an_error() -> None:
    model = _model()
    model.replay_buffer = type(model.replay_buffer)(
        100, model.observation_space, model.action_space, env=model.env, n_envs=2, n_sampled_goal=4
    )
    teacher_venv = make_vec_env(ENV, n_envs=2, seed=5, env_kwargs=GOAL, **HELD)
    with pytest.raises(InvalidConfigError, match="buffer_size: the teacher's 150 decisions fill the replay buffer"):
        fill_replay_buffer(model.replay_buffer, teacher_venv, episodes=2, seed=5)


def test_hybrid_actions_take_the_teachers_hybrid_decisions() -> None:
    hybrid = GOAL | {"action_type": "hybrid"}
    venv = make_vec_env(ENV, n_envs=2, seed=0, env_kwargs=hybrid, **HELD)
    model = SAC("MultiInputPolicy", venv, replay_buffer_class=HerReplayBuffer, buffer_size=1000, seed=0, device="cpu")
    teacher = fill_replay_buffer(
        model.replay_buffer, make_vec_env(ENV, n_envs=2, seed=5, env_kwargs=hybrid, **HELD), 2, 5
    )
    assert teacher.actions.shape == (150, 2 + 3)  # the end-effector part, then the joints'
    assert teacher.record["violating_control_steps"] == 0


def test_the_model_round_trips_with_its_cloning_settings(tmp_path: Path) -> None:
    model, _ = _sacfd(bc_weight=2.0)
    model.q_filter = False
    model.save(tmp_path / "model")
    loaded = SACWithDemonstrations.load(tmp_path / "model.zip", env=model.env, device="cpu")
    assert (loaded.bc_weight, loaded.bc_batch_size, loaded.q_filter, loaded.demonstrations) == (2.0, 64, False, None)


def test_the_trainer_builds_the_cloning_learner(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    hyper = ["learning_starts=80", "batch_size=32", "buffer_size=3000", "policy_kwargs=dict(net_arch=[16, 16])"]
    clone = "replay_demonstrations={episodes: 2, bc_weight: 0.5, q_filter: false}"
    argv = ["--algo", "her", "--env", ENV, "--timesteps", "160", "--seed", "0", "--n-envs", "2", "--out", str(tmp_path)]
    argv += ["--eval-freq", "160", "--eval-episodes", "1", "--final-eval-episodes", "1", "--no-progress-bar"]
    assert main([*argv, "--hyperparams", *hyper, clone]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["demonstrations"]["bc_weight"] == 0.5 and metrics["demonstrations"]["q_filter"] is False
    progress = (tmp_path / "tb" / "progress.csv").read_text().splitlines()
    assert "train/bc_loss" in progress[0].split(",")
    with pytest.raises(SystemExit):
        main(["--algo", "her", "--env", ENV, "--out", str(tmp_path / "tqc"), "--hyperparams", "model_class=tqc", clone])
    assert "replay_demonstrations.bc_weight > 0 needs model_class: sac, got TQC" in capsys.readouterr().err
    assert not (tmp_path / "tqc").exists()

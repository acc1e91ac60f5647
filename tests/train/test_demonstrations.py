"""Demonstrations and behaviour cloning: the teacher's data, the fit, the features, and a tiny `--algo bc` run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

from rcc_gym.envs.sb3 import make_sb3_vec_env  # noqa: E402
from rcc_gym.errors import InvalidConfigError  # noqa: E402
from rcc_gym.train.cli import main  # noqa: E402
from rcc_gym.train.demonstrations import DEFAULTS, clone, collect, parse_demonstrations  # noqa: E402
from rcc_gym.train.features import WithoutJointVelocities  # noqa: E402

ENV = "RCC-3R-Reach-v0"
JV = {"safety_filter": "rcc", "action_type": "joint_velocity", "success_bonus": 1.0}


@pytest.fixture(scope="module")
def demos():
    return collect(ENV, 4, seed=3_000_000, num_envs=2, **JV)


def test_collect_records_every_step_of_the_teacher_through_the_filter(demos) -> None:
    steps = 300
    assert demos.observations.shape == (4 * steps, 2 * 3 + 3 * 2)
    assert demos.actions.shape == (4 * steps, 3) and demos.returns.shape == (4 * steps,)
    assert np.all(np.abs(demos.actions) <= 1.0)
    assert demos.solved.all() and demos.successes.all()
    assert demos.violating_steps == 0
    # the teacher ends at the target: the last steps earn the bonus, held for ever after (1 - 0.02 m) / (1 - 0.99)
    assert demos.returns[-1] > 90.0


def test_collect_needs_joint_velocity_actions() -> None:
    with pytest.raises(InvalidConfigError, match="joint_velocity"):
        collect(ENV, 1, seed=0, safety_filter="rcc", action_type="operational")


def test_clone_fits_the_teacher_and_sets_the_spread(demos) -> None:
    torch.manual_seed(0)
    venv = make_sb3_vec_env(ENV, 2, seed=0, **JV)
    kwargs = {"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "features_extractor_class": WithoutJointVelocities}
    model = PPO("MlpPolicy", venv, policy_kwargs=kwargs | {"features_extractor_kwargs": {"n": 3}}, seed=0)
    obs, act = torch.as_tensor(demos.observations), torch.as_tensor(demos.actions)

    def mse() -> float:
        with torch.no_grad():
            return float(((model.policy.get_distribution(obs).distribution.mean - act) ** 2).mean())

    before = mse()
    fit = clone(model.policy, demos, epochs=100, batch_size=256, log_std=-1.5)
    after = mse()
    assert after == pytest.approx(fit["action_mse"], rel=0.5)
    assert after < 0.5 * before
    assert torch.allclose(model.policy.log_std, torch.full((3,), -1.5))
    venv.close()


def test_features_leave_the_joint_velocities_out() -> None:
    from gymnasium.spaces import Box

    space = Box(-10.0, 10.0, (12,), np.float32)
    extractor = WithoutJointVelocities(space, n=3)
    obs = torch.arange(12, dtype=torch.float32)[None]
    out = extractor(obs)
    assert extractor.features_dim == 9
    assert out.tolist() == [[0, 1, 2, 6, 7, 8, 9, 10, 11]]
    with pytest.raises(InvalidConfigError, match="n must be"):
        WithoutJointVelocities(space, n=6)


@pytest.mark.parametrize(
    "bad, match",
    [({"episodes": 0}, "episodes"), ({"teacher": "oracle"}, "teacher"), ({"speed": 1}, "unknown"), (3, "mapping")],
)
def test_bad_demonstrations_are_named(bad, match: str) -> None:
    with pytest.raises(InvalidConfigError, match=match):
        parse_demonstrations(bad)


def test_demonstrations_defaults() -> None:
    assert parse_demonstrations(None) is None
    assert parse_demonstrations(True) == DEFAULTS
    assert parse_demonstrations({"episodes": 8})["episodes"] == 8


def test_tiny_bc_run_clones_then_trains_without_a_violation(tmp_path: Path) -> None:
    argv = ["--algo", "bc", "--env", ENV, "--timesteps", "256", "--seed", "0", "--out", str(tmp_path)]
    argv += ["--eval-freq", "256", "--eval-episodes", "1", "--final-eval-episodes", "4", "--no-progress-bar"]
    argv += ["--hyperparams", "n_envs=2", "n_steps=64", "batch_size=64", "n_epochs=1"]
    argv += ["demonstrations={episodes: 4, epochs: 5, batch_size: 256}"]
    argv += ["policy_kwargs=dict(net_arch=dict(pi=[32, 32], vf=[32, 32]))"]
    assert main(argv) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["action_type"] == "joint_velocity"
    d = m["demonstrations"]
    assert d["samples"] == 4 * 300 and d["teacher_success_rate"] == 1.0 and d["violating_steps"] == 0
    assert 0.0 <= d["cloned_success_rate"] <= 1.0 and d["cloned_violating_steps"] == 0
    assert m["violating_steps_train"] == 0 and m["control_steps_train"] >= 256
    model = PPO.load(tmp_path / "model.zip", device="cpu")
    assert isinstance(model.policy.features_extractor, WithoutJointVelocities)


def test_bc_needs_joint_velocity_actions(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    argv = ["--algo", "bc", "--env", ENV, "--action-type", "operational", "--timesteps", "64", "--out", str(tmp_path)]
    with pytest.raises(SystemExit):
        main(argv)
    assert "joint_velocity" in capsys.readouterr().err


def test_dagger_labels_the_student_s_states_with_the_teacher_s_action(demos) -> None:
    venv = make_sb3_vec_env(ENV, 2, seed=0, **JV)
    kwargs = {"net_arch": {"pi": [32, 32], "vf": [32, 32]}, "features_extractor_class": WithoutJointVelocities}
    model = PPO("MlpPolicy", venv, policy_kwargs=kwargs | {"features_extractor_kwargs": {"n": 3}}, seed=0)
    own = collect(ENV, 2, seed=3_000_100, num_envs=2, student=model, every=30, **JV)
    assert own.observations.shape == (2 * 10, 12) and own.actions.shape == (20, 3)
    assert own.violating_steps == 0
    # an untrained student does not reach; the labels are the teacher's straight action from where it is
    assert not own.successes.any()
    assert np.all(np.abs(own.actions) <= 1.0) and np.abs(own.actions).max() > 0.1
    both = demos + own
    assert both.actions.shape[0] == demos.actions.shape[0] + 20 and both.successes.shape == (6,)
    venv.close()


def test_bc_recipe_in_the_docs_is_the_file() -> None:
    from rcc_gym.train.hyperparams import load_hyperparams

    docs = (Path(__file__).resolve().parents[2] / "docs" / "rl.md").read_text()
    section = " ".join(docs.split("## Behaviour cloning, then PPO", 1)[1].split("\n## ", 1)[0].split())
    for env_id in ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0"):
        block = load_hyperparams("bc", env_id)
        d = parse_demonstrations(block["demonstrations"])
        assert (d["episodes"], d["epochs"], d["batch_size"], d["log_std"], d["gain"]) == (3072, 25, 2048, -2.0, 20.0)
        assert (block["n_timesteps"], block["learning_rate"], block["target_kl"]) == (2_000_000, "lin_3e-5", 0.01)
        assert block["action_type"] == "joint_velocity"
    assert "3072 fresh episodes" in section and "25 epochs of minibatches of 2048" in section
    assert "`log_std` to −2" in section and "2 M steps" in section and "`target_kl=0.01`" in section
    assert "decaying from 3e-5" in section and "`20·(q_n − q)`" in section
    wall = parse_demonstrations(load_hyperparams("bc", "RCC-7R-Wall-v0")["demonstrations"])
    assert (wall["episodes"], wall["starts"]) == (3072, 2)

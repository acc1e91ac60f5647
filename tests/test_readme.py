"""The README's promises: two Quickstart commands, shared with CI, and an example that runs."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(lang: str, text: str = README) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def test_quickstart_has_two_commands_and_ci_runs_the_test_one():
    quickstart = README.split("## Quickstart", 1)[1]
    commands = [line for line in _blocks("bash", quickstart)[0].splitlines() if line.strip()]
    assert commands == ["make demo", "make test"]
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_fifteen_line_example_runs():
    code = _blocks("python")[0]
    assert len(code.strip().splitlines()) <= 16
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert namespace["cost"] == 0.0
    assert 0.0 <= namespace["closest"] < 1.0


def test_defaults_quoted_in_the_readme_match_the_code():
    import inspect

    import gymnasium as gym

    import rcc_gym  # noqa: F401
    from rcc_gym.control import RccFilter
    from rcc_gym.envs.reach import ArmReachEnv
    from rcc_gym.envs.registration import MAX_EPISODE_STEPS, PAPER_FILTER_OPTIONS
    from rcc_gym.robots.specs import ARM_3R, ARM_7R, ARM_7R_WALL

    env_defaults = inspect.signature(ArmReachEnv).parameters
    filter_defaults = inspect.signature(RccFilter).parameters
    assert "0.5 m/s for the 3R, 1 m/s for the 7R" in README
    assert (ARM_3R.ee_speed, ARM_7R.ee_speed, ARM_7R_WALL.ee_speed) == (0.5, 1.0, 1.0)
    assert "`success_radius` (2 cm)" in README and env_defaults["success_radius"].default == 0.02
    assert "300 steps per episode" in README and MAX_EPISODE_STEPS == 300
    assert "`dt = 0.01 s`" in README and env_defaults["dt"].default == 0.01
    assert "`h = 10 m/s`" in README and filter_defaults["h"].default == 10.0
    wall = PAPER_FILTER_OPTIONS["7r_wall"]
    assert "`ex_max = 10³`, envelope 1 cm" in README and wall["ex_max"] == 1e3 and wall["envelope"] == 0.01
    assert wall["stop_test"] == "bound" and "provable stop bound" in README
    assert gym.spec("RCC-7R-Wall-v0").max_episode_steps == MAX_EPISODE_STEPS


def test_training_recipe_quoted_in_the_readme_is_the_file():
    """The PPO recipe the README describes is the one `python -m train` reads."""
    pytest.importorskip("stable_baselines3")
    from train.hyperparams import load_hyperparams

    assert "6 M steps, 64 envs in one batched env" in README and "[256, 256], γ = 0.99" in README
    for env_id in ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0", "RCC-7R-Wall-v0"):
        block = load_hyperparams("ppo", env_id)
        assert (block["n_timesteps"], block["n_envs"], block["vec_env"], block["gamma"]) == (
            6_000_000,
            64,
            "batched",
            0.99,
        )
        assert block["n_steps"] * block["n_envs"] == 4096 and 4096 // block["batch_size"] * block["n_epochs"] == 80
        assert block["env_kwargs"]["filter_kwargs"] == {"displaced": "damped_centre"}
        reach = env_id != "RCC-7R-Wall-v0"
        assert block["learning_rate"] == "lin_3e-4"
        assert block["env_kwargs"].get("success_bonus") == (1.0 if reach else 0.1)
    assert "The learning rate decays linearly from 3e-4\nto 0" in README
    assert "1 on the reach\ntasks, 0.1 at the wall" in README
    assert 'filter_kwargs={"displaced": "damped_centre"}' in README
    assert "default 0" in README and '`RccFilter(..., backend="numpy")`' in README

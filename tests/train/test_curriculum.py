"""The start curriculum (the batched env's StartPool, the pool of greedy misses) and the batched evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import rcc_gym  # noqa: E402, F401  (registers the ids)
from rcc_gym.envs.vector import StartPool  # noqa: E402
from rcc_gym.errors import InvalidConfigError  # noqa: E402
from rcc_gym.evaluation import evaluate_batched, evaluate_policy_with_costs  # noqa: E402
from rcc_gym.train.cli import main  # noqa: E402
from rcc_gym.train.curriculum import CURRICULUM_SEED_OFFSET, greedy_misses, parse_hard_starts, proportional  # noqa: E402

ENV = "RCC-3R-Reach-v0"
FILTER = {"safety_filter": "rcc", "filter_kwargs": {"displaced": "damped_centre"}}


def _pool(n_episodes: int, fraction: float, n: int = 3) -> StartPool:
    rng = np.random.default_rng(0)
    return StartPool(rng.uniform(-1, 1, (n_episodes, n)), rng.uniform(-1, 1, (n_episodes, n)), fraction)


def _vec(pool: StartPool | None, num_envs: int = 8, **kwargs):
    return gym.make_vec(
        ENV, num_envs, vectorization_mode="vector_entry_point", start_pool=pool, max_episode_steps=5, **kwargs
    )


def _rows_in(rows: np.ndarray, pool_rows: np.ndarray) -> np.ndarray:
    return np.array([np.any(np.all(r == pool_rows, axis=1)) for r in rows])


def test_every_reset_replays_the_pool_at_fraction_one() -> None:
    pool = _pool(4, 1.0)
    venv = _vec(pool)
    batched = venv.unwrapped
    arm = gym.make(ENV, safety_filter=None).unwrapped
    venv.reset(seed=0)
    for episode in range(3):  # the first reset, then two autoresets (episodes of 5 steps; NEXT_STEP)
        for i in range(batched.num_envs):
            k = np.flatnonzero(np.all(batched.q[i] == pool.starts, axis=1))
            assert len(k) == 1, f"episode {episode}, env {i}: the start is not from the pool"
            np.testing.assert_array_equal(batched.target_configuration[i], pool.target_configurations[k[0]])
            expected = arm.kinematics.forward(pool.target_configurations[k[0]])
            np.testing.assert_allclose(batched.target[i], expected, atol=1e-12)
        for _ in range(6):
            venv.step(np.zeros((batched.num_envs, 2)))


def test_a_fraction_of_resets_replays_the_pool_and_options_override_it() -> None:
    pool = _pool(3, 0.5)
    venv = _vec(pool, num_envs=400)
    venv.reset(seed=0)
    share = _rows_in(venv.unwrapped.q, pool.starts).mean()
    assert 0.4 < share < 0.6
    venv.reset(seed=0, options={"q": np.zeros(3)})  # given starts are never replaced
    assert not _rows_in(venv.unwrapped.target_configuration, pool.target_configurations).any()
    venv = _vec(_pool(3, 0.0), num_envs=50)
    venv.reset(seed=0)
    assert not _rows_in(venv.unwrapped.q, pool.starts).any()


@pytest.mark.parametrize(
    ("pool", "named"),
    [
        (StartPool(np.zeros((2, 2)), np.zeros((2, 2)), 0.5), "start_pool.starts"),
        (StartPool(np.zeros((2, 3)), np.zeros((3, 3)), 0.5), "same shape"),
        (StartPool(np.zeros((0, 3)), np.zeros((0, 3)), 0.5), "start_pool.starts"),
        (StartPool(np.zeros((2, 3)), np.full((2, 3), 2.0), 0.5), "start_pool.target_configurations"),
        (StartPool(np.zeros((2, 3)), np.zeros((2, 3)), 1.5), "start_pool.fraction"),
        ((np.zeros((2, 3)), np.zeros((2, 3)), 0.5), "StartPool"),
    ],
)
def test_bad_pool_is_named(pool, named: str) -> None:
    with pytest.raises(InvalidConfigError, match=named):
        _vec(pool)


def test_pool_holds_exactly_the_episodes_the_controller_misses() -> None:
    """Each of 24 episodes replayed in the single env: the pool is its misses, no more, no fewer."""
    episodes = 24
    pool = greedy_misses(ENV, episodes, 0.3, seed=1, num_envs=10, **FILTER)  # batches of 10, 10 and 4
    env = gym.make(ENV, **FILTER)
    controller = proportional(ENV, 5.0)
    misses = []
    for j in range(episodes):
        obs, _ = env.reset(seed=CURRICULUM_SEED_OFFSET + 100_000 + j)
        start, target_configuration = env.unwrapped.q.copy(), env.unwrapped.target_configuration.copy()
        for _ in range(300):
            obs, _, _, _, info = env.step(controller.predict(obs)[0])
        if not info["is_success"]:
            misses.append((start, target_configuration))
    assert 0 < len(misses) < episodes  # both kinds among these episodes: the check can tell them apart
    np.testing.assert_allclose(pool.starts, [s for s, _ in misses], atol=1e-12)
    np.testing.assert_allclose(pool.target_configurations, [t for _, t in misses], atol=1e-12)
    assert pool.fraction == 0.3


def test_no_miss_is_a_clear_error() -> None:
    with pytest.raises(InvalidConfigError, match="missed none"):
        greedy_misses(ENV, 2, 0.5, seed=0, safety_filter="none")


@pytest.mark.parametrize(
    ("value", "named"),
    [
        ({"episodes": 10}, "hard_starts"),
        ({"episodes": 0, "fraction": 0.5}, "hard_starts.episodes"),
        ({"episodes": 2.5, "fraction": 0.5}, "hard_starts.episodes"),
        ({"episodes": 10, "fraction": -0.1}, "hard_starts.fraction"),
        ("yes", "hard_starts"),
    ],
)
def test_bad_hard_starts_is_named(value, named: str) -> None:
    with pytest.raises(InvalidConfigError, match=named):
        parse_hard_starts(value)
    assert parse_hard_starts(None) is None
    assert parse_hard_starts({"episodes": 4, "fraction": 1}) == (4, 1.0)


def test_training_run_with_hard_starts_records_its_pool(tmp_path: Path) -> None:
    argv = ["--algo", "ppo", "--env", ENV, "--timesteps", "256", "--seed", "0", "--out", str(tmp_path)]
    argv += ["--eval-freq", "256", "--eval-episodes", "1", "--final-eval-episodes", "1", "--no-progress-bar"]
    argv += ["--hyperparams", "n_envs=4", "n_steps=64", "batch_size=64", "n_epochs=1"]
    argv += ["hard_starts={'episodes': 64, 'fraction': 0.5}"]
    assert main(argv) == 0
    record = json.loads((tmp_path / "metrics.json").read_text())["hard_starts"]
    assert record["episodes"] == 64 and record["fraction"] == 0.5
    assert 0 < record["misses"] < 64


def test_hard_starts_needs_the_batched_env(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    argv = ["--algo", "sac", "--env", ENV, "--timesteps", "10", "--out", str(tmp_path), "--no-progress-bar"]
    with pytest.raises(SystemExit):
        main([*argv, "--hyperparams", "hard_starts={'episodes': 8, 'fraction': 0.5}"])
    assert "hard_starts needs vec_env: batched" in capsys.readouterr().err


def test_the_pool_comes_from_the_training_filter() -> None:
    """The same episodes: the greedy controller misses more through the filter than on the raw arm."""
    filtered = greedy_misses(ENV, 128, 0.5, seed=0, **FILTER)
    raw = greedy_misses(ENV, 128, 0.5, seed=0, safety_filter="none")
    assert len(filtered.starts) > 2 * len(raw.starts)


def test_batched_evaluation_is_the_single_env_evaluation() -> None:
    """The same episodes give the same successes, distances and misses at a limit, 7 envs at a time."""
    controller = proportional(ENV, 5.0)
    batched = evaluate_batched(controller, ENV, 30, 1_000_000, num_envs=7, **FILTER)
    single = evaluate_policy_with_costs(controller, ENV, 30, 1_000_000, **FILTER)
    assert batched["successes"] == single["successes"]
    assert 0 < sum(single["successes"]) < 30  # both outcomes among these episodes
    assert batched["misses_at_a_limit"] == single["misses_at_a_limit"] > 0
    assert batched["mean_final_distance"] == pytest.approx(single["mean_final_distance"], abs=1e-9)
    assert batched["violating_steps"] == single["violating_steps"] == 0
    assert batched["mean_filter_p"] == pytest.approx(single["mean_filter_p"], abs=1e-9)
    rate = single["success_rate"]
    assert batched["standard_error"] == pytest.approx((rate * (1 - rate) / 30) ** 0.5)


def test_batched_evaluation_refuses_what_it_cannot_do() -> None:
    controller = proportional(ENV, 5.0)
    with pytest.raises(InvalidConfigError, match="episodes"):
        evaluate_batched(controller, ENV, 0, 0)
    controller.action_repeat = 4
    with pytest.raises(InvalidConfigError, match="evaluate_policy_with_costs"):
        evaluate_batched(controller, ENV, 2, 0)


def test_reach_ceiling_batched_prints_the_single_env_rows(capsys: pytest.CaptureFixture) -> None:
    """``--batched``: the controller's rows as the single-env evaluation prints them, standard error included."""
    from benchmarks.reach_ceiling import main as ceiling_main

    def rows(argv: list[str]) -> dict[str, list[str]]:
        ceiling_main(["--env", ENV, "--episodes", "12", "--displaced", "damped_centre", *argv])
        lines = [line.split("|") for line in capsys.readouterr().out.splitlines() if line.startswith("| RCC-")]
        return {f"{row[2].strip()} {row[3].strip()}": row for row in lines}

    single, batched = rows([]), rows(["--batched"])
    assert set(batched) == {"proportional rcc", "proportional none"}  # no joint-space rows
    for key, row in batched.items():
        rate, error = row[4].split("±")
        assert float(rate) > 0.0 and float(error) >= 0.0
        assert row[4:] == single[key][4:]  # success, distance, misses at a limit, violating steps, mean p

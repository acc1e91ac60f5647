"""``python -m train --backend rllib``: RLlib PPO on the batched env counts every training step's violations."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rcc_gym.distributed import ray_installed
from rcc_gym.envs import COST_KINDS
from rcc_gym.errors import InvalidConfigError

pytestmark = pytest.mark.skipif(not ray_installed(), reason="ray is not installed: pip install 'rcc_gym[ray]'")

ENV = "RCC-3R-Reach-v0"
TIMESTEPS = 2048  # 2 iterations of 16 envs x 64 steps


def _train(out: Path, safety_filter: str) -> dict:
    from rcc_gym.train.cli import main

    argv = ["--algo", "ppo", "--backend", "rllib", "--env", ENV, "--safety-filter", safety_filter]
    argv += ["--timesteps", str(TIMESTEPS), "--n-envs", "16", "--eval-freq", "1024", "--eval-episodes", "2"]
    argv += ["--final-eval-episodes", "3", "--seed", "0", "--out", str(out)]
    assert main(argv) == 0
    return json.loads((out / "metrics.json").read_text())


@pytest.fixture(scope="module")
def runs(local_ray, tmp_path_factory) -> dict[str, tuple[Path, dict]]:
    base = tmp_path_factory.mktemp("rllib")
    return {f: (base / f, _train(base / f, f)) for f in ("rcc", "none")}


def test_every_training_step_is_counted(runs) -> None:
    for _, m in runs.values():
        assert m["timesteps"] == TIMESTEPS == m["train_steps_counted"]
        assert m["iterations"] == 2 and m["n_envs"] == 16 and m["backend"] == "rllib"
        assert m["settings"]["train_batch_size_per_learner"] == 1024


def test_no_violation_through_the_filter_and_many_without(runs) -> None:
    filtered, raw = runs["rcc"][1], runs["none"][1]
    assert filtered["violations_train"] == dict.fromkeys(COST_KINDS, 0) and filtered["violating_steps_train"] == 0
    assert raw["violating_steps_train"] > 0 and raw["violations_train"]["acceleration"] > 0


def test_periodic_evaluations_are_logged(runs) -> None:
    out, _ = runs["rcc"]
    lines = [json.loads(line) for line in (out / "evaluations.jsonl").read_text().splitlines()]
    assert [(e["timesteps"], e["final"], e["episodes"]) for e in lines] == [
        (0, False, 2),
        (1024, False, 2),
        (2048, True, 3),
    ]
    assert all(0.0 <= e["success_rate"] <= 1.0 and e["violations_eval"]["position"] == 0 for e in lines)


def test_the_checkpoint_replays_the_final_evaluation(runs) -> None:
    from rcc_gym.evaluation import evaluate
    from rcc_gym.train.cli import EVAL_SEED_OFFSET

    out, m = runs["rcc"]
    row = evaluate(ENV, "rcc", str(out / "checkpoint"), 3, seed=EVAL_SEED_OFFSET)  # the final evaluation's episodes
    assert row["mean_final_distance"] == m["mean_final_distance"]
    assert row["successes"] == m["final_eval"]["successes"]


def test_unsupported_options_are_named(local_ray, tmp_path: Path) -> None:
    from rcc_gym.train.rllib import ppo_settings

    with pytest.raises(InvalidConfigError, match="normalize"):
        ppo_settings({"normalize": True}, 1000, 0)
    from rcc_gym.train.cli import main

    with pytest.raises(SystemExit):
        main(["--algo", "ppo", "--backend", "rllib", "--env", ENV, "--safety-filter", "qp", "--out", str(tmp_path)])

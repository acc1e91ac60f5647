"""``rcc-gym eval --ray``: Ray tasks give the sequential rows; failed tasks are retried, then reported."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import pytest

from rcc_gym import cli
from rcc_gym.distributed import evaluate_on_ray, plan_tasks, ray_installed
from rcc_gym.evaluation import evaluate, evaluate_chunk

pytestmark = pytest.mark.skipif(not ray_installed(), reason="ray is not installed: pip install 'rcc_gym[ray]'")

TIMINGS = ("wall_clock_s", "filter_time_us")
GRID = [
    (env, filt, agent)
    for env in ("RCC-3R-Reach-v0", "RCC-7R-Wall-v0")
    for filt in ("none", "rcc")
    for agent in ("reckless", "random")
]


def _untimed(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMINGS} for r in rows]


def test_tasks_cover_every_episode_once() -> None:
    tasks = plan_tasks(GRID[:2], episodes=5, chunk=2)
    expected = [(0, 0, 2), (0, 2, 2), (0, 4, 1), (1, 0, 2), (1, 2, 2), (1, 4, 1)]
    assert [(t.row, t.first, t.count) for t in tasks] == expected


def test_ray_rows_equal_the_sequential_rows(local_ray) -> None:
    episodes, seed = 3, 5
    rows, failures = evaluate_on_ray(GRID, episodes, seed, chunk=2, progress=False)
    assert failures == []
    sequential = [evaluate(*combo, episodes, seed) for combo in GRID]
    assert _untimed(rows) == _untimed(sequential)  # counts, successes, distances: all of it, exactly
    raw_3r = rows[0]
    assert raw_3r["filter"] == "none" and sum(raw_3r["violations"].values()) > 0  # the comparison is not of zeros
    assert all(sum(r["violations"].values()) == 0 for r in rows if r["filter"] == "rcc")


def test_cli_ray_writes_the_sequential_json_and_csv(local_ray, tmp_path: Path) -> None:
    argv = ["eval", "--env", "RCC-3R-Reach-v0", "--filter", "none,rcc", "--agent", "reckless", "--episodes", "3"]
    assert cli.main([*argv, "--seed", "2", "--out", str(tmp_path / "seq.json")]) == 0
    assert cli.main([*argv, "--seed", "2", "--out", str(tmp_path / "ray.json"), "--ray", "--chunk", "2"]) == 0
    seq, ray_ = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("seq", "ray"))
    assert _untimed(ray_) == _untimed(seq)
    seq_csv, ray_csv = (list(csv.reader((tmp_path / f"{n}.csv").open())) for n in ("seq", "ray"))
    timing_column = seq_csv[0].index("filter_time_us")
    assert [r[:timing_column] for r in ray_csv] == [r[:timing_column] for r in seq_csv]


def test_a_crashed_worker_and_a_raising_task_are_retried(local_ray, tmp_path: Path) -> None:
    attempts = tmp_path / "attempts"
    attempts.mkdir()

    def flaky_chunk(env_id, filter_name, agent_name, first, count, seed=0, **kwargs):
        tag = attempts / f"{filter_name}-{first}"
        tries = len(list(attempts.glob(f"{tag.name}.*")))
        (attempts / f"{tag.name}.{tries}").touch()
        if tries == 0 and filter_name == "none" and first == 2:
            os._exit(1)  # the worker process dies: Ray retries the task (a system failure)
        if tries == 0 and filter_name == "rcc" and first == 0:
            raise RuntimeError("transient failure")  # an exception: retried because retry_exceptions=True
        return evaluate_chunk(env_id, filter_name, agent_name, first, count, seed, **kwargs)

    grid = GRID[:4:2]  # 3R: none and rcc, reckless
    rows, failures = evaluate_on_ray(grid, 4, 0, chunk=2, max_retries=2, progress=False, run_chunk=flaky_chunk)
    assert failures == []
    assert _untimed(rows) == _untimed([evaluate(*combo, 4, 0) for combo in grid])
    tries = sorted(p.name for p in attempts.iterdir())
    assert tries == ["none-0.0", "none-2.0", "none-2.1", "rcc-0.0", "rcc-0.1", "rcc-2.0"]


def test_a_task_failing_every_retry_is_reported_not_dropped(local_ray, tmp_path: Path) -> None:
    attempts = tmp_path / "attempts"
    attempts.mkdir()

    def broken_rcc(env_id, filter_name, agent_name, first, count, seed=0, **kwargs):
        if filter_name == "rcc" and first == 2:
            (attempts / str(len(list(attempts.iterdir())))).touch()
            raise RuntimeError("the filter is broken on this node")
        return evaluate_chunk(env_id, filter_name, agent_name, first, count, seed, **kwargs)

    grid = GRID[:4:2]
    rows, failures = evaluate_on_ray(grid, 4, 0, chunk=2, max_retries=1, progress=False, run_chunk=broken_rcc)
    assert [(r["filter"], r["episodes"]) for r in rows] == [("none", 4)]
    assert len(failures) == 1 and (failures[0].filter, failures[0].failed_chunks) == ("rcc", [(2, 3)])
    assert "RuntimeError: the filter is broken on this node" in failures[0].errors[0]
    assert len(list(attempts.iterdir())) == 2  # the first try and one retry
    row = failures[0].as_row()
    assert row["failed_episodes"] == [[2, 3]] and "broken" in row["error"]


def test_cli_names_a_failed_row_and_exits_1(local_ray, tmp_path: Path, capsys) -> None:
    corrupt = tmp_path / "policy.zip"
    corrupt.write_bytes(b"not a zip archive")
    out = tmp_path / "e.json"
    argv = ["eval", "--env", "RCC-3R-Reach-v0", "--filter", "rcc", "--agent", f"reckless,{corrupt}", "--episodes", "2"]
    assert cli.main([*argv, "--out", str(out), "--ray"]) == 1
    rows = json.loads(out.read_text())
    assert [r["agent"] for r in rows] == ["reckless", str(corrupt)]
    assert "error" not in rows[0] and rows[0]["violations"]["position"] == 0
    assert "stable-baselines3 model archive" in rows[1]["error"] and rows[1]["failed_episodes"] == [[0, 1]]
    assert "FAILED" in out.with_suffix(".csv").read_text()
    assert f"FAILED RCC-3R-Reach-v0 / rcc / {corrupt}" in capsys.readouterr().err


@pytest.mark.parametrize("chunk", [1, 4])
def test_any_chunk_size_gives_the_same_row(local_ray, chunk: int) -> None:
    combo = ("RCC-7R-Wall-v0", "none", "random")
    rows, _ = evaluate_on_ray([combo], 3, 7, chunk=chunk, progress=False)
    assert _untimed(rows) == _untimed([evaluate(*combo, 3, 7)])

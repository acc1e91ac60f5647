"""The rcc-gym command: eval is seeded and reproducible, and measures real differences."""

from __future__ import annotations

import json

from rcc_gym.cli import main


def _eval(tmp_path, name, *extra):
    out = tmp_path / f"{name}.json"
    args = [
        "eval",
        "--env",
        "RCC-3R-Reach-v0,RCC-7R-Wall-v0",
        "--filter",
        "none,rcc",
        "--agent",
        "bangbang",
        "--episodes",
        "2",
        "--seed",
        "7",
        "--out",
        str(out),
        *extra,
    ]
    assert main(args) == 0
    return json.loads(out.read_text()), out


def test_eval_rows_keys_and_reproducible(tmp_path):
    rows, out = _eval(tmp_path, "a")
    again, _ = _eval(tmp_path, "b")
    assert len(rows) == 4
    keys = {
        "env",
        "filter",
        "agent",
        "episodes",
        "steps",
        "violations",
        "min_wall_distance",
        "success_rate",
        "mean_final_distance",
        "fallbacks",
        "filter_time_us",
    }
    for row, other in zip(rows, again, strict=True):
        assert keys <= set(row)
        assert set(row["violations"]) == {"position", "velocity", "acceleration", "collision"}
        assert row["violations"] == other["violations"]
        assert row["steps"] == other["steps"]
        assert row["mean_final_distance"] == other["mean_final_distance"]
    assert out.with_suffix(".csv").exists()
    by = {(r["env"], r["filter"]): r for r in rows}
    for env in ("RCC-3R-Reach-v0", "RCC-7R-Wall-v0"):
        assert sum(by[(env, "none")]["violations"].values()) > 0
        assert sum(by[(env, "rcc")]["violations"].values()) == 0
    assert by[("RCC-3R-Reach-v0", "rcc")]["min_wall_distance"] is None
    assert by[("RCC-7R-Wall-v0", "rcc")]["min_wall_distance"] >= 0.0


def test_demo_writes_figure_and_records(tmp_path):
    assert main(["demo", "--env", "RCC-3R-Reach-v0", "--steps", "60", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    assert main(["plot", str(tmp_path / "demo_rcc.npz"), "--out", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").exists()


def test_eval_proportional_operator_reaches_and_bad_agents_are_usage_errors(tmp_path):
    import pytest

    out = tmp_path / "p.json"
    args = ["eval", "--env", "RCC-3R-Reach-v0", "--filter", "rcc", "--agent", "proportional", "--episodes", "3"]
    assert main([*args, "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())
    assert row["success_rate"] > 0.0 and sum(row["violations"].values()) == 0
    assert len(row["successes"]) == 3 and row["steps"] == 3 * 300
    for bad in (["--agent", "nope"], ["--agent", "proportional", "--action-type", "joint_velocity"]):
        with pytest.raises(SystemExit) as exc:
            main([*args, *bad, "--out", str(out)])
        assert exc.value.code == 2

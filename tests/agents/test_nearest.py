"""The nearest-configuration solver and teacher: exact solutions in the box, consistent along the path, reaching."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rcc_gym  # noqa: F401
from rcc_gym.agents.nearest import TOLERANCE, NearestConfigurationOperator, NearestSolver, straight_action
from rcc_gym.errors import InvalidConfigError
from rcc_gym.evaluation import run_episode


def _episode(env_id: str, seed: int) -> tuple[gym.Env, NearestSolver]:
    env = gym.make(env_id, safety_filter=None, action_type="joint_velocity")
    env.reset(seed=seed)
    arm = env.unwrapped
    return env, NearestSolver(arm.kinematics, arm.limits)


@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", "RCC-7R-Reach-v0"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nearest_configuration_reaches_the_target_inside_the_box_no_farther_than_the_drawn_one(
    env_id: str, seed: int
) -> None:
    env, solver = _episode(env_id, seed)
    arm = env.unwrapped
    q0, drawn = arm.q, arm.target_configuration
    q = solver.solve(q0, arm.target, drawn, np.random.default_rng(seed))
    assert q is not None
    assert np.linalg.norm(arm.kinematics.forward(q) - arm.target) < TOLERANCE
    lo, hi = solver.box
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    assert np.all(lo > arm.limits.q_min) and np.all(hi < arm.limits.q_max)  # strictly inside the ranges
    w = solver.weights
    assert np.linalg.norm(w * (q - q0)) <= np.linalg.norm(w * (drawn - q0)) + 1e-6  # the drawn one is feasible
    env.close()


def test_the_nearest_configuration_is_the_same_from_any_point_of_the_segment_to_it() -> None:
    env, solver = _episode("RCC-7R-Reach-v0", 3)
    arm = env.unwrapped
    rng = np.random.default_rng(0)
    q_n = solver.solve(arm.q, arm.target, arm.target_configuration, rng)
    for t in (0.3, 0.7):
        q_t = arm.q + t * (q_n - arm.q)
        again = solver.solve(q_t, arm.target, arm.target_configuration, rng)
        np.testing.assert_allclose(again, q_n, atol=2e-3)
    env.close()


def test_wall_solution_keeps_the_clearance() -> None:
    env, solver = _episode("RCC-7R-Wall-v0", 0)
    arm = env.unwrapped
    q = solver.solve(arm.q, arm.target, arm.target_configuration, np.random.default_rng(0))
    assert q is not None
    import mujoco

    data = mujoco.MjData(arm.model)
    arm.kinematics.update(data, q, jacobians=False)
    assert arm.kinematics.distances(data).min() >= solver.clearance - 1e-6
    env.close()


def test_straight_action_keeps_the_direction_and_the_action_box() -> None:
    env, _ = _episode("RCC-7R-Reach-v0", 0)
    lim = env.unwrapped.limits
    q = np.zeros(7)
    goal = np.linspace(-2.0, 2.0, 7)
    a = straight_action(q, goal, lim, gain=5.0)
    assert np.max(np.abs(a)) == pytest.approx(1.0)
    v = np.where(a > 0, a * lim.v_max, -a * lim.v_min)  # the joint velocity the env makes of it
    np.testing.assert_allclose(v / np.linalg.norm(v), goal / np.linalg.norm(goal), atol=1e-12)
    near = straight_action(q, goal * 1e-3, lim, gain=5.0)  # close by: proportional, no scaling
    np.testing.assert_allclose(np.where(near > 0, near * lim.v_max, -near * lim.v_min), 5e-3 * goal, atol=1e-12)
    env.close()


@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", "RCC-7R-Reach-v0"])
def test_teacher_reaches_the_target_through_the_default_filter_without_a_violation(env_id: str) -> None:
    env = gym.make(env_id, action_type="joint_velocity")  # the env's default filter options
    teacher = NearestConfigurationOperator(env, seed=0)
    for seed in (1_000_000, 1_000_001):
        record = run_episode(env, teacher, seed=seed)
        assert record.success[-1]
        assert not record.violating.any()
    env.close()


def test_teacher_rejects_operational_actions_and_bad_gains() -> None:
    env = gym.make("RCC-3R-Reach-v0")
    with pytest.raises(InvalidConfigError, match="joint_velocity or hybrid"):
        NearestConfigurationOperator(env)
    env.close()
    env = gym.make("RCC-3R-Reach-v0", action_type="joint_velocity")
    with pytest.raises(InvalidConfigError, match="gain"):
        NearestConfigurationOperator(env, gain=0.0)
    arm = env.unwrapped
    with pytest.raises(InvalidConfigError, match="margin"):
        NearestSolver(arm.kinematics, arm.limits, margin=-0.1)
    with pytest.raises(InvalidConfigError, match="starts"):
        NearestSolver(arm.kinematics, arm.limits, starts=-1)
    env.close()


def test_reach_ceiling_prints_the_teacher_s_rows(capsys: pytest.CaptureFixture) -> None:
    from benchmarks.reach_ceiling import main as ceiling_main

    ceiling_main(["--env", "RCC-3R-Reach-v0", "--episodes", "2", "--nearest"])
    rows = [line.split("|") for line in capsys.readouterr().out.splitlines() if "| nearest |" in line]
    assert [row[3].strip() for row in rows] == ["rcc", "none"]
    assert rows[0][4].strip().startswith("1.00") and rows[0][7].strip() == "0"  # solved, no violation

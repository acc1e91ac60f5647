"""The nearest-configuration solver and teacher: exact solutions in the box, consistent along the path, reaching."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rcc_gym  # noqa: F401
from rcc_gym.agents.nearest import (
    TOLERANCE,
    VIA_REACHED,
    NearestConfigurationOperator,
    NearestSolver,
    heading,
    straight_action,
)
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


@pytest.mark.parametrize(("seed", "waypoints"), [(1_000_127, 1), (1_000_050, 2)])
def test_wall_path_keeps_clear_where_the_straight_segment_to_the_nearest_configuration_crosses_the_wall(
    seed: int, waypoints: int
) -> None:
    env, _ = _episode("RCC-7R-Wall-v0", seed)
    arm = env.unwrapped
    solver = NearestSolver(arm.kinematics, arm.limits, starts=2)  # the wall's demonstrations' solver
    q0, target, drawn = arm.q, arm.target, arm.target_configuration
    nearest = solver.solve(q0, target, drawn, np.random.default_rng(0))
    assert solver.segment_clearance(q0, nearest) < 0.0  # the straight segment goes through the wall
    path = solver.path(q0, target, drawn, np.random.default_rng(0))
    assert path.shape == (waypoints, 7)  # another nearest configuration (1), or a via one first (2)
    starts = [q0, *path[:-1]]
    assert min(solver.segment_clearance(a, b) for a, b in zip(starts, path, strict=True)) >= solver.path_clearance
    assert np.linalg.norm(arm.kinematics.forward(path[-1]) - target) < TOLERANCE
    lo, hi = solver.box
    assert np.all(path >= lo - 1e-9) and np.all(path <= hi + 1e-9)
    env.close()


def test_solver_s_clearance_gradient_is_the_derivative_of_the_wall_distances() -> None:
    import mujoco

    env, solver = _episode("RCC-7R-Wall-v0", 0)
    kin = env.unwrapped.kinematics
    data = mujoco.MjData(kin.model)
    rng = np.random.default_rng(1)
    lim = env.unwrapped.limits

    def distances(q: np.ndarray) -> np.ndarray:
        kin.update(data, q, jacobians=False)
        return kin.distances(data)

    for _ in range(5):
        q = rng.uniform(lim.q_min, lim.q_max)
        gradient = solver.distance_gradient(q)  # the Jacobian of the solver's clearance constraints
        h = 1e-6
        numeric = np.stack([(distances(q + h * e) - distances(q - h * e)) / (2 * h) for e in np.eye(7)], axis=1)
        np.testing.assert_allclose(gradient, numeric, atol=1e-5)
    env.close()


def test_path_is_the_nearest_configuration_without_obstacles() -> None:
    env, solver = _episode("RCC-7R-Reach-v0", 3)
    arm = env.unwrapped
    path = solver.path(arm.q, arm.target, arm.target_configuration, np.random.default_rng(0))
    nearest = solver.solve(arm.q, arm.target, arm.target_configuration, np.random.default_rng(0))
    np.testing.assert_array_equal(path, nearest[None])
    env.close()


def test_heading_passes_the_via_configuration_then_aims_at_the_goal() -> None:
    goal, via = np.zeros((2, 3)), np.array([[1.0, 1.0, 1.0], [np.nan] * 3])
    q = np.array([[0.5, 0.5, 0.5], [0.2, 0.2, 0.2]])
    np.testing.assert_array_equal(heading(q, via, goal), [[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    q[0] = 1.0 - 0.5 * VIA_REACHED  # within reach of the via configuration: passed, for good
    np.testing.assert_array_equal(heading(q, via, goal), goal)
    assert np.isnan(via).all()
    np.testing.assert_array_equal(heading(np.full((2, 3), 0.5), via, goal), goal)


@pytest.mark.parametrize("seed", [1_000_017, 1_000_050])  # another nearest configuration; a via one
def test_wall_teacher_reaches_targets_behind_the_wall_that_the_straight_path_misses(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = gym.make("RCC-7R-Wall-v0", action_type="joint_velocity")
    record = run_episode(env, NearestConfigurationOperator(env, seed=0), seed=seed)
    assert record.success[-1] and not record.violating.any()
    # the same teacher straight at the plain nearest configuration: the filter stops the arm at the wall
    monkeypatch.setattr(
        NearestSolver, "path", lambda self, q0, target, hint, rng: self.solve(q0, target, hint, rng)[None]
    )
    record = run_episode(env, NearestConfigurationOperator(env, seed=0), seed=seed)
    assert not record.success[-1] and not record.violating.any()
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
    with pytest.raises(InvalidConfigError, match="segment_samples"):
        NearestSolver(arm.kinematics, arm.limits, segment_samples=1)
    with pytest.raises(InvalidConfigError, match="path_clearance"):
        NearestSolver(arm.kinematics, arm.limits, path_clearance=float("nan"))
    env.close()


def test_reach_ceiling_prints_the_teacher_s_rows(capsys: pytest.CaptureFixture) -> None:
    from benchmarks.reach_ceiling import main as ceiling_main

    ceiling_main(["--env", "RCC-3R-Reach-v0", "--episodes", "2", "--nearest"])
    rows = [line.split("|") for line in capsys.readouterr().out.splitlines() if "| nearest |" in line]
    assert [row[3].strip() for row in rows] == ["rcc", "none"]
    assert rows[0][4].strip().startswith("1.00") and rows[0][7].strip() == "0"  # solved, no violation

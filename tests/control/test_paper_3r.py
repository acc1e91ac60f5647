"""The paper's first simulation (IV-A, 3R planar arm) at the level of the law.

Run with ``-s`` to see the measured figures printed by each test.
"""

from __future__ import annotations

import numpy as np
import pytest

from rcc_gym.control import RccFilter
from rcc_gym.paper.scenarios import (
    LIMITS_3R,
    ScenarioLog,
    paper_3r_targets,
    planar_forward,
    planar_jacobian,
    run_paper_3r,
)

TOL = 1e-9
"""Slack [rad], [rad/s] on positions and velocities."""

ACC_TOL = 1e-6
"""Slack [rad/s²] on accelerations: the velocity slack ``TOL`` divided by ``dt = 0.01 s``, with margin."""

AT_LIMIT = 1e-3
"""A joint within this distance [rad] of a position limit "sits at" it."""

DT = 0.01


def test_the_scenario_arm_is_the_env_arm() -> None:
    """Limits and link lengths of IV-A are those of ``RCC-3R-Reach-v0`` (its spec and MJCF model)."""
    import gymnasium as gym

    import rcc_gym  # noqa: F401  (registers the ids)

    env = gym.make("RCC-3R-Reach-v0", safety_filter=None)
    arm = env.unwrapped
    for name in ("q_min", "q_max", "v_min", "v_max", "a_min", "a_max"):
        assert np.array_equal(getattr(LIMITS_3R, name), getattr(arm.limits, name)), name
    q = np.random.default_rng(0).uniform(LIMITS_3R.q_min, LIMITS_3R.q_max, (5, 3))
    for qi in q:
        assert np.allclose(planar_forward(qi), arm.kinematics.forward(qi), atol=1e-12)
    env.close()


@pytest.fixture(scope="module")
def log() -> ScenarioLog:
    return run_paper_3r()


@pytest.fixture(scope="module")
def strawman() -> ScenarioLog:
    return run_paper_3r(scheme="algorithm1")


def violations(log: ScenarioLog) -> dict[str, int]:
    """Number of (iteration, joint) entries outside each limit."""
    lim = log.limits
    return {
        "position": int(np.sum((log.q < lim.q_min - TOL) | (log.q > lim.q_max + TOL))),
        "velocity": int(np.sum((log.v < lim.v_min - TOL) | (log.v > lim.v_max + TOL))),
        "acceleration": int(np.sum((log.a < lim.a_min - ACC_TOL) | (log.a > lim.a_max + ACC_TOL))),
    }


def at_limit(log: ScenarioLog) -> np.ndarray:
    """(T,) whether some joint sits at a position limit after each step."""
    lim, q = log.limits, log.q[1:]
    return np.any((q - lim.q_min < AT_LIMIT) | (lim.q_max - q < AT_LIMIT), axis=-1)


def ee_step(log: ScenarioLog) -> np.ndarray:
    """(T,) end-effector displacement [m] during each step."""
    x = np.vstack([planar_forward(log.q[0])[None], log.x])
    return np.linalg.norm(np.diff(x, axis=0), axis=-1)


def test_every_constraint_is_satisfied_at_every_iteration(log: ScenarioLog) -> None:
    counts = violations(log)
    lim = log.limits
    print(
        f"\n[IV-A] {len(log.t)} iterations, violations {counts}; "
        f"peak |v| {np.abs(log.v).max(axis=0).round(3)}, peak |a| {np.abs(log.a).max(axis=0).round(3)}, "
        f"closest to a position limit {np.min(np.minimum(lim.q_max - log.q, log.q - lim.q_min)):.2e} rad, "
        f"fallbacks {int(log.fallback.sum())}, p in [{log.p.min():.2e}, {log.p.max():.2e}]"
    )
    assert counts == {"position": 0, "velocity": 0, "acceleration": 0}
    assert not log.fallback.any()
    assert np.all((log.p >= 0.0) & (log.p <= 1.0))
    # Not vacuous: the run presses on the limits it respects.
    assert np.abs(log.a).max() > 0.99 * 5.0
    assert np.any(np.isclose(np.abs(log.v), lim.v_max, atol=1e-6))
    assert at_limit(log).sum() > 100


def _replay(second_task: bool, steps: int = 120) -> np.ndarray:
    """IV-A step by step, as in :func:`run_paper_3r`, with or without the second task. Returns q (steps+1, 3)."""
    filt = RccFilter(LIMITS_3R, DT, displaced="centre", law="hierarchy", h=10.0)
    q, v_prev = np.array([0.2, 0.7, 0.6]), np.zeros(3)
    targets = paper_3r_targets(planar_forward(q), steps, DT)
    j2 = np.array([[0.0, 0.0, 1.0]])
    qs = [q]
    for k in range(steps):
        secondary = (j2, 30.0 * (0.5 - q[2:3])) if second_task and 0.6 <= k * DT < 1.0 else None
        res = filt.operational(q, v_prev, planar_jacobian(q), targets[k], planar_forward, secondary=secondary)
        v_prev = res.command
        q = q + v_prev * DT
        qs.append(q)
    return np.array(qs)


def test_second_task_drives_q3_toward_half_a_radian(log: ScenarioLog) -> None:
    """From 0.6 s to 1 s, ``ẋ₂ = 30(0.5 - q₃)`` at second priority (23): q₃ moves toward 0.5 rad.

    The counterfactual run without the second task shows the motion is the
    task's doing: there q₃ keeps rising toward its limit.
    """
    with_task = _replay(True)
    without = _replay(False)
    np.testing.assert_array_equal(with_task, log.q[: len(with_task)])  # the replay is the scenario
    i0, i1 = 60, 100  # q at t = 0.6 s and t = 1.0 s
    q3, q3_free = with_task[:, 2], without[:, 2]
    print(
        f"\n[IV-A second task] q3(0.6 s) = {q3[i0]:.3f}, q3(1.0 s) = {q3[i1]:.3f} rad; "
        f"without the task q3(1.0 s) = {q3_free[i1]:.3f} rad"
    )
    assert abs(q3[i1] - 0.5) < abs(q3[i0] - 0.5) - 0.1
    assert q3[i1] < q3_free[i1] - 0.3
    # Tracking in the window. The hierarchy (23) gives the first task priority in
    # v_b, but the scaling (26) applies one p to the whole v_b: the large second-task
    # request (30·0.6 rad/s against a box ~0.1 rad/s wide) shrinks p and so slows the
    # tracking too. Measured, not asserted; the run without the task tracks within 2 cm.
    err = np.linalg.norm(log.x[i0:i1] - log.target[i0:i1], axis=-1)
    err_free = np.linalg.norm(planar_forward(without[i0 + 1 : i1 + 1]) - log.target[i0:i1], axis=-1)
    print(
        f"  tracking error 0.6-1 s: max {err.max() * 100:.1f} cm with the task, {err_free.max() * 100:.1f} cm without"
    )
    assert err_free.max() < 0.02


def test_motion_goes_on_while_a_joint_sits_at_its_limit(log: ScenarioLog, strawman: ScenarioLog) -> None:
    """III: with ``q_b`` at the centre of ``E_C`` the end effector keeps moving while a joint is at its limit.

    Algorithm 1 (scaling from ``q(k)``) is the contrast: at the limit its motion
    is scaled to (almost) zero, as the paper says.
    """
    mask = at_limit(log) & (log.t < 3.0)  # while the moving target is tracked
    steps = ee_step(log)[mask]
    joints = np.flatnonzero(
        np.any(np.minimum(log.limits.q_max - log.q[1:], log.q[1:] - log.limits.q_min) < AT_LIMIT, 0)
    )
    straw = ee_step(strawman)[at_limit(strawman) & (strawman.t < 3.0)]
    print(
        f"\n[IV-A at the limit] {mask.sum()} steps with joint(s) {joints + 1} at a limit; "
        f"EE step median {np.median(steps) * 1e3:.2f} mm, 10th percentile {np.percentile(steps, 10) * 1e3:.2f} mm; "
        f"Algorithm 1: {straw.size} steps, median {np.median(straw) * 1e3:.3f} mm"
    )
    assert mask.sum() > 100
    assert np.mean(steps > 5e-4) > 0.9  # > 0.5 mm per step (the target moves ~3 mm per step)
    assert np.median(steps) > 1e-3
    assert straw.size > 50 and np.median(straw) < 1e-5


def test_algorithm1_violates_the_acceleration_limits(strawman: ScenarioLog) -> None:
    """The strawman (intuitive constraints (6), scaling from ``q(k)``) breaks (8) on the same scenario."""
    counts = violations(strawman)
    print(f"\n[IV-A Algorithm 1] violations {counts}; peak |a| {np.abs(strawman.a).max(axis=0).round(1)} rad/s²")
    assert counts["acceleration"] > 10
    assert np.abs(strawman.a).max() > 5 * 5.0


def test_scenario_is_deterministic() -> None:
    a, b = run_paper_3r(duration=1.0), run_paper_3r(duration=1.0)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.v, b.v)

"""The wall: no penetration with the filter (both stop tests), penetration without it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rcc_gym  # noqa: F401
from rcc_gym.agents import make_agent
from rcc_gym.control import braking_displacement
from rcc_gym.envs.registration import PAPER_FILTER_OPTIONS
from rcc_gym.evaluation import run_episode

CASES = [("reckless", "operational"), ("random", "joint_velocity"), ("bangbang", "joint_velocity")]


def _episodes(filter_name, stop_test, agent, action_type, episodes, seed=100):
    kwargs = {"filter_kwargs": {"stop_test": stop_test}} if filter_name == "rcc" else {}
    env = gym.make("RCC-7R-Wall-v0", safety_filter=filter_name, action_type=action_type, **kwargs)
    return [run_episode(env, make_agent(agent, env, seed=seed + i), seed=seed + i) for i in range(episodes)]


@pytest.mark.parametrize(("agent", "action_type"), CASES)
def test_stop_bound_never_penetrates_nor_breaks_limits(agent, action_type):
    records = _episodes("rcc", "bound", agent, action_type, episodes=6)
    distances = np.concatenate([r.distance for r in records])
    costs = np.concatenate([r.costs for r in records])
    assert distances.min() >= 0.0
    assert costs.sum() == 0.0
    print(f"bound {agent}: min distance {1000 * distances.min():.2f} mm over {len(distances)} steps")


@pytest.mark.parametrize(("agent", "action_type"), CASES)
def test_paper_stop_test_keeps_joint_limits_and_reports_every_graze(agent, action_type):
    # The paper's test (16) is a heuristic (its II-D-1): a link can enter the wall (measured over
    # 40 seeds of joint-velocity operators: up to 7.7 mm deep). It must never be silent about it.
    # The paper's scheme throughout (q_b at the maximal deceleration, its scaling), not the env's defaults.
    paper = PAPER_FILTER_OPTIONS["7r_wall"] | {"stop_test": "paper", "redundancy": "scaling"}
    env = gym.make("RCC-7R-Wall-v0", action_type=action_type, filter_kwargs=paper)
    arm = env.unwrapped
    for i in range(6):
        agent_ = make_agent(agent, env, seed=100 + i)
        obs, _ = env.reset(seed=100 + i)
        agent_.reset()
        for _ in range(300):
            obs, _, _, truncated, info = env.step(agent_(obs))
            assert info["cost_position"] + info["cost_velocity"] + info["cost_acceleration"] == 0.0
            if info["cost_collision"]:
                assert info["filter_fallback"] and info["filter_incompatible"]
            assert np.all(np.isfinite(arm.v))
            if truncated:
                break


def test_reckless_operator_reaches_the_wall():
    # The operator really drives the arm at the wall: with the filter it ends up close to it,
    # and without the filter it goes through (so the test above is not passing by luck).
    filtered = _episodes("rcc", "bound", "reckless", "operational", episodes=4)
    assert min(r.distance.min() for r in filtered) < 0.05
    raw = _episodes("none", None, "reckless", "operational", episodes=4)
    assert sum(r.costs[:, 3].sum() for r in raw) > 0
    assert min(r.distance.min() for r in raw) < 0.0


def test_bound_keeps_its_invariant():
    # docs/stop_bound.md: with stop_test="bound", every pair keeps d >= B = sum_j reach*|brake(v_j)|.
    env = gym.make("RCC-7R-Wall-v0", filter_kwargs={"stop_test": "bound"})
    arm = env.unwrapped
    agent = make_agent("reckless", env, seed=3)
    worst = np.inf
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        agent.reset()
        for _ in range(300):
            obs, *_ = env.step(agent(obs))
            d = arm.kinematics.distances(arm.data)
            brake = np.abs(braking_displacement(arm.v, arm.limits, arm.dt))
            worst = min(worst, float(np.min(d - arm.kinematics.reach @ brake)))
    assert worst >= -1e-12


def test_link_near_the_wall_at_speed_brakes_at_full_deceleration():
    # A state set from outside: a link 2 mm from the wall moving into it at full speed.
    env = gym.make("RCC-7R-Wall-v0")
    arm = env.unwrapped
    env.reset(seed=0)
    q = np.array([0.0, 0.62, 0.0, 0.9, 0.0, 0.5, 0.0])
    arm.set_state(q)
    for _ in range(400):  # creep toward the wall until a link is 2 mm from it
        if arm.kinematics.distances(arm.data).min() < 0.002:
            break
        arm.set_state(arm.q + np.array([0.0, 0.002, 0.0, 0.0, 0.0, 0.0, 0.0]))
    arm.set_state(arm.q, np.array([0.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
    _, _, _, _, info = env.step(np.array([1.0, 0.0, 0.0], dtype=np.float32))
    assert info["filter_fallback"] or info["filter_braking"] > 0
    assert np.all(np.isfinite(arm.v))
    # braking at full deceleration from 1.5 rad/s on the moving joint
    assert arm.v[1] == pytest.approx(1.5 + arm.limits.a_min[1] * arm.dt)


@pytest.mark.parametrize("release", ["default", None])
def test_paper_wall_scenario_events(release: str | None):
    from rcc_gym.paper.figures import wall_events

    kwargs = {} if release == "default" else {"filter_kwargs": {"release": None}}
    env = gym.make("RCC-7R-Wall-v0", max_episode_steps=300, **kwargs)
    rec = run_episode(env, make_agent("paper", env))
    events = wall_events(rec)
    assert rec.costs.sum() == 0.0
    assert events["joint limit reached"] is not None
    assert events["braking near the wall"] is not None
    assert 0.0 <= events["min distance [m]"] < 0.02
    if release == "default":  # the release lets the links slide along the wall, 9.5 mm clear at least
        assert events["min distance [m]"] >= env.get_wrapper_attr("filter").release
        return
    # pinned at the envelope: the proximal joints stop on the wall while a wrist joint goes on moving
    settle = events["each DOF at rest from"]
    assert settle["DOF1"] is not None and settle["DOF4"] is not None
    assert settle["DOF7"] is None or settle["DOF7"] > max(settle["DOF1"], settle["DOF4"])


def _reversals(options: dict | None) -> float:
    """Share of steps of the paper's operator at the wall with an acceleration reversal above half a limit."""
    from benchmarks.task_quality import chatter_steps

    env = gym.make("RCC-7R-Wall-v0", **({"filter_kwargs": options} if options else {}))
    record = run_episode(env, make_agent("paper", env))
    assert record.costs.sum() == 0.0 and np.nanmin(record.distance) >= 0.0
    return float(chatter_steps(record).mean())


def test_the_default_filter_does_not_chatter_at_the_wall():
    # The paper's IV-B scheme alternates between the acceleration limits (the stop test switching on and off,
    # q_b on the edge of the box, docs/control_law.md); the defaults (graded braking, SNS, damped centre) do not.
    paper = PAPER_FILTER_OPTIONS["7r_wall"] | {"redundancy": "scaling", "braking": "pin"}
    assert _reversals(paper) > 0.3
    assert _reversals(paper | {"braking": "graded"}) < _reversals(paper) - 0.05  # the stop test's part
    assert _reversals(None) < 0.05

"""The executed motion stays within every limit with the filter, and leaves them without it.

Each scenario runs whole episodes (300 steps, the registered ``max_episode_steps``)
under a scripted operator and checks every step twice: the env's own ``info``
costs, and an independent recomputation from ``env.unwrapped.q`` / ``.v``
against ``env.unwrapped.limits`` (tolerances in :mod:`tests.envs.helpers`:
1e-9 rad, 1e-9 rad/s, 1e-9 rad/s per step of velocity change, 0 m of
penetration). The same scenarios without the filter, or with naive clipping,
do break the limits: the checks can fail.

These checks are stricter than the env's counters and only one way round (every
step the env counts is found here). That the counters equal an exact recount,
both ways and at the thresholds, is :mod:`tests.envs.test_counters`; that the stop
bound keeps its margin, not only the arm out of the wall, is
:mod:`tests.envs.test_stop_margin`.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from .helpers import (
    ACTION_TYPES,
    BUILTIN_IDS,
    KINDS,
    OPERATORS,
    WALL_ID,
    Record,
    make,
    run_episode,
    run_episodes,
    wall_seeking_operator,
)

SEEDS = range(3)
SLOW_SEEDS = range(3, 15)


def assert_compliant(rec: Record) -> None:
    assert rec.steps > 0
    assert rec.non_finite == 0, "a NaN/inf reached q, v or the observation"
    assert rec.env_costs == dict.fromkeys(KINDS, 0), f"the env counted violations: {rec.env_costs}"
    assert rec.found == dict.fromkeys(KINDS, 0), f"the independent check found violations: {rec.found}"


def assert_consistent(rec: Record) -> None:
    # Every step the env counts is also found by the (equal or stricter) independent check.
    assert rec.env_only == dict.fromkeys(KINDS, 0), f"env and independent check disagree: {rec.env_only}"


# -- with the filter ----------------------------------------------------------------------


@pytest.mark.parametrize("operator", list(OPERATORS))
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_filter_keeps_every_limit(env_id: str, action_type: str, operator: str) -> None:
    env = make(env_id, action_type=action_type, safety_filter="rcc")
    rec = run_episodes(env, OPERATORS[operator], SEEDS)
    assert_compliant(rec)
    assert_consistent(rec)
    if operator == "full_speed":
        # The scenario presses on the position limits (so the check is not vacuous).
        assert rec.min_limit_margin < 0.05


FILTER_VARIANTS = {
    "scaling": {"redundancy": "scaling", "braking": "pin", "displaced": "centre"},
    "sns_full": {"redundancy": "sns_full", "braking": "graded", "displaced": "damped_centre"},
    "lsq": {"redundancy": "lsq", "braking": "graded", "displaced": "damped_centre"},
}
"""Filter options other than the ids' defaults: the paper's scaling and braking, and every option of this package on."""


@pytest.mark.parametrize("variant", list(FILTER_VARIANTS))
@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_filter_options_keep_every_limit(env_id: str, variant: str) -> None:
    """The guarantees do not depend on the options: every operator, operational and hybrid actions."""
    for action_type in ("operational", "hybrid"):
        env = make(env_id, action_type=action_type, safety_filter="rcc", filter_kwargs=FILTER_VARIANTS[variant])
        operators = dict(OPERATORS) | ({"wall": wall_seeking_operator} if env_id == WALL_ID else {})
        if action_type != "operational":
            operators.pop("wall", None)
        for make_operator in operators.values():
            rec = run_episodes(env, make_operator, range(2))
            assert_compliant(rec)
            assert_consistent(rec)
            assert rec.min_distance >= 0.0 or env_id != WALL_ID


@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_filter_keeps_the_arm_off_the_wall(action_type: str) -> None:
    env = make(WALL_ID, action_type=action_type, safety_filter="rcc")
    rec = Record()
    for name, make_operator in {"wall": wall_seeking_operator, **OPERATORS}.items():
        if name == "wall" and action_type != "operational":
            continue
        part = run_episodes(env, make_operator, SEEDS)
        assert_compliant(part)
        rec.merge(part)
    assert_consistent(rec)
    assert rec.min_distance >= 0.0
    if action_type == "operational":
        # The wall-seeking operator brings a link within 2 cm of the wall: the obstacle rows are exercised.
        assert rec.min_distance < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_filter_keeps_every_limit_many_episodes(env_id: str, action_type: str) -> None:
    env = make(env_id, action_type=action_type, safety_filter="rcc")
    operators = dict(OPERATORS)
    if env_id == WALL_ID and action_type == "operational":
        operators["wall"] = wall_seeking_operator
    for make_operator in operators.values():
        rec = run_episodes(env, make_operator, SLOW_SEEDS)
        assert_compliant(rec)


@st.composite
def operator_scripts(draw: st.DrawFn) -> tuple[str, str, list[tuple[float, int]]]:
    env_id = draw(st.sampled_from(BUILTIN_IDS))
    action_type = draw(st.sampled_from(ACTION_TYPES))
    # piecewise-constant actions: (value of every axis as a multiple of a random sign pattern, hold)
    segments = draw(
        st.lists(st.tuples(st.sampled_from([-1.0, -0.5, 0.0, 0.5, 1.0]), st.integers(1, 60)), min_size=1, max_size=8)
    )
    return env_id, action_type, segments


@settings(max_examples=25, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(script=operator_scripts(), seed=st.integers(0, 2**31 - 1))
def test_filter_keeps_every_limit_property(script: tuple[str, str, list[tuple[float, int]]], seed: int) -> None:
    """Property: for any start (seed) and any piecewise-constant operator, no violation."""
    env_id, action_type, segments = script
    env = make(env_id, action_type=action_type, safety_filter="rcc", max_episode_steps=150)
    rng = np.random.default_rng(seed)
    dim = env.action_space.shape[0]
    actions = [
        (scale * rng.choice([-1.0, 1.0], size=dim)).astype(np.float32) for scale, hold in segments for _ in range(hold)
    ]
    step = {"k": 0}

    def act(env_: object) -> np.ndarray:
        a = actions[min(step["k"], len(actions) - 1)]
        step["k"] += 1
        return a

    assert_compliant(run_episode(env, act, seed))


# -- without the filter, or with naive clipping: the same scenarios break the limits ------------


def _raw_record(env_id: str, action_type: str, safety_filter: str | None) -> Record:
    env = make(env_id, action_type=action_type, safety_filter=safety_filter)
    rec = Record()
    operators = dict(OPERATORS)
    if env_id == WALL_ID and action_type == "operational":
        operators["wall"] = wall_seeking_operator
    for make_operator in operators.values():
        rec.merge(run_episodes(env, make_operator, SEEDS))
    return rec


@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_without_filter_limits_are_violated(env_id: str, action_type: str) -> None:
    rec = _raw_record(env_id, action_type, None)
    assert_consistent(rec)
    assert rec.env_costs["position"] > 0 and rec.found["position"] > 0
    assert rec.env_costs["acceleration"] > 0 and rec.found["acceleration"] > 0
    if action_type != "joint_velocity":
        # The damped pseudo-inverse asks for any joint speed; a joint-velocity action is scaled by v_max.
        assert rec.env_costs["velocity"] > 0 and rec.found["velocity"] > 0
    else:
        assert rec.found["velocity"] == 0
    if env_id == WALL_ID:
        assert rec.env_costs["collision"] > 0 and rec.found["collision"] > 0
        assert rec.min_distance < 0.0


@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_clipping_keeps_velocity_but_breaks_position_and_acceleration(env_id: str, action_type: str) -> None:
    rec = _raw_record(env_id, action_type, "clip")
    assert_consistent(rec)
    assert rec.found["velocity"] == 0 and rec.env_costs["velocity"] == 0
    assert rec.env_costs["position"] > 0 and rec.found["position"] > 0
    assert rec.env_costs["acceleration"] > 0 and rec.found["acceleration"] > 0


def test_paper_stop_test_is_a_heuristic_and_never_silent() -> None:
    """The paper's obstacle test (16)-(17) (``stop_test="paper"``) is a heuristic (its II-D-1).

    A found counterexample: joint-velocity bang-bang, seed 4, drives a link into the wall
    (about 2.5 mm deep) although every joint brakes at its maximum. The joint limits still
    hold, every step in the wall is reported (``filter_fallback``/``filter_incompatible``),
    and the provable stop bound (the env's default, ``stop_test="bound"``) avoids it.
    """
    seed = 4
    paper = make(WALL_ID, action_type="joint_velocity", filter_kwargs={"stop_test": "paper"})
    operator = OPERATORS["bang_bang"](np.random.default_rng(seed), 7)
    rec = run_episode(paper, operator, seed, keep_infos=True)
    assert_consistent(rec)
    assert rec.found["position"] == rec.found["velocity"] == rec.found["acceleration"] == 0
    assert rec.found["collision"] > 0 and rec.min_distance < 0.0
    in_wall = [info for info in rec.infos if info["cost_collision"] > 0.0]
    assert all(info["filter_fallback"] or info["filter_incompatible"] for info in in_wall)

    bound = make(WALL_ID, action_type="joint_velocity")
    operator = OPERATORS["bang_bang"](np.random.default_rng(seed), 7)
    assert_compliant(run_episode(bound, operator, seed))

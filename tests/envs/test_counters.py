"""The env's violation counters equal an independent recount, step by step, in both directions.

Every executed step is recounted from the ``q`` and ``v`` read off the env (and
from signed distances computed on a separate ``MjData`` with MuJoCo itself)
with the tolerances the env documents
(:data:`tests.envs.helpers.DOCUMENTED_TOLERANCE`). ``info["cost_<kind>"]``,
``info["cost"]``, the running totals ``info["episode_cost*"]`` and
``info["min_obstacle_distance"]`` must equal the recount at every step: a
counter that misses a violation fails, and so does one that counts a step that
is within the tolerance.

The driven runs (the raw arm pushed hard, and the filtered arm) make violations
frequent but rarely put a step near a threshold. The crafted steps do: each limit
is broken by 1e-6 to 2e-3 beyond its tolerance, approached within the tolerance,
and approached from inside, so that a counter whose threshold is off by 1e-3 (in
either direction) is caught.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from rcc_gym.envs.reach import VIOLATION_TOLERANCE

from .helpers import (
    BUILTIN_IDS,
    DOCUMENTED_TOLERANCE,
    KINDS,
    OPERATORS,
    WALL_ID,
    collision_pairs,
    recount,
    wall_seeking_operator,
)

STEPS = 150  # per episode of the driven runs
MARGINS = (1e-6, 1e-5, 1e-4, 9e-4, 2e-3)  # beyond the tolerance, in the limit's unit
N_ENVS = 4


def test_violation_tolerance_is_the_documented_one() -> None:
    assert VIOLATION_TOLERANCE == DOCUMENTED_TOLERANCE


class Recount:
    """The independent account of one env (or one row of the batched env)."""

    def __init__(self, model: mujoco.MjModel, limits: Any, dt: float) -> None:
        self.model, self.limits, self.dt = model, limits, dt
        self.data = mujoco.MjData(model)
        self.pairs = collision_pairs(model)
        self.totals = dict.fromkeys(KINDS, 0.0)

    def distances(self, q: np.ndarray) -> np.ndarray:
        self.data.qpos[: q.size] = q
        mujoco.mj_kinematics(self.model, self.data)
        return np.array(
            [mujoco.mj_geomDistance(self.model, self.data, int(g), int(o), 10.0, None) for g, o in self.pairs]
        )

    def step(self, q: np.ndarray, v: np.ndarray, v_prev: np.ndarray) -> tuple[dict[str, float], np.ndarray]:
        d = self.distances(q)
        costs = {kind: float(c) for kind, c in recount(q, v, v_prev, self.limits, self.dt, d).items()}
        for kind in KINDS:
            self.totals[kind] += costs[kind]
        return costs, d

    def compare(self, info: dict[str, Any], costs: dict[str, float], d: np.ndarray, where: str) -> None:
        """``info`` (one env's entries) against the recount of the same step."""
        got = {kind: float(info[f"cost_{kind}"]) for kind in KINDS}
        assert got == costs, f"{where}: env counted {got}, recount {costs}"
        assert float(info["cost"]) == sum(costs.values()), where
        got_totals = {kind: float(info[f"episode_cost_{kind}"]) for kind in KINDS}
        assert got_totals == self.totals, f"{where}: env totals {got_totals}, recount {self.totals}"
        assert float(info["episode_cost"]) == sum(self.totals.values()), where
        if len(self.pairs):
            assert float(info["min_obstacle_distance"]) == pytest.approx(float(d.min()), abs=1e-12), where


def _limits_and_dt(env_id: str) -> tuple[Any, float]:
    arm = gym.make(env_id, safety_filter=None).unwrapped
    return arm.limits, arm.dt


# -- driven runs: the single env --------------------------------------------------------------


@pytest.mark.parametrize("action_type", ["operational", "joint_velocity"])
@pytest.mark.parametrize("safety_filter", [None, "rcc"])
@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_counters_equal_the_recount(env_id: str, safety_filter: str | None, action_type: str) -> None:
    env = gym.make(env_id, safety_filter=safety_filter, action_type=action_type, max_episode_steps=STEPS)
    arm = env.unwrapped
    operators = dict(OPERATORS)
    if env_id == WALL_ID and action_type == "operational":
        operators["wall"] = wall_seeking_operator
    dim = env.action_space.shape[0]
    counted = dict.fromkeys(KINDS, 0.0)
    steps = 0
    for seed, (name, make_operator) in enumerate(operators.items()):
        operator = make_operator(np.random.default_rng(seed), dim)
        env.reset(seed=seed)
        rec = Recount(arm.model, arm.limits, arm.dt)
        v_prev = arm.v.copy()
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(operator(env))
            done = terminated or truncated
            costs, d = rec.step(arm.q.copy(), arm.v.copy(), v_prev)
            rec.compare(info, costs, d, f"{name}, seed {seed}, step {steps}")
            v_prev = arm.v.copy()
            steps += 1
        for kind in KINDS:
            counted[kind] += rec.totals[kind]
    if safety_filter is None:
        # The raw arm breaks the limits often, but not on every step: both answers are checked.
        kinds = ["position", "acceleration"]
        kinds += ["velocity"] if action_type == "operational" else []  # a joint-velocity action stays within v_max
        kinds += ["collision"] if env_id == WALL_ID and action_type == "operational" else []  # the wall seeker's
        for kind in kinds:
            assert 0 < counted[kind] < steps, f"{kind}: {counted[kind]} of {steps} steps"
    else:
        assert counted == dict.fromkeys(KINDS, 0.0)


# -- driven runs: the batched env -------------------------------------------------------------


def _batched_run(vec: gym.vector.VectorEnv, env_id: str, actions: Any, steps: int) -> dict[str, float]:
    """Step ``vec`` ``steps`` times with ``actions(k)``; compare every env's info with its recount."""
    base = vec.unwrapped
    limits, dt = _limits_and_dt(env_id)
    model = gym.make(env_id, safety_filter=None).unwrapped.model
    recs = [Recount(model, limits, dt) for _ in range(vec.num_envs)]
    v_prev = base.v.copy()
    for k in range(steps):
        _, _, terminated, truncated, infos = vec.step(actions(k))
        assert not (terminated.any() or truncated.any()), "the run must stay within one episode"
        q, v = base.q.copy(), base.v.copy()
        for i, rec in enumerate(recs):
            costs, d = rec.step(q[i], v[i], v_prev[i])
            rec.compare({key: value[i] for key, value in infos.items()}, costs, d, f"env {i}, step {k}")
        v_prev = v
    return {kind: sum(rec.totals[kind] for rec in recs) for kind in KINDS}


@pytest.mark.parametrize("safety_filter", [None, "rcc"])
@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_batched_counters_equal_the_recount(env_id: str, safety_filter: str | None) -> None:
    vec = gym.make_vec(
        env_id, N_ENVS, vectorization_mode="vector_entry_point", safety_filter=safety_filter, max_episode_steps=1000
    )
    vec.reset(seed=11)
    rng = np.random.default_rng(11)
    dim = vec.single_action_space.shape[0]
    # bang-bang: a random sign pattern per env, held for 30 steps
    patterns = np.sign(rng.uniform(-1.0, 1.0, (10, N_ENVS, dim))).astype(np.float32)
    counted = _batched_run(vec, env_id, lambda k: patterns[k // 30], 300)
    if safety_filter is None:
        kinds = ["position", "velocity", "acceleration"] + (["collision"] if env_id == WALL_ID else [])
        for kind in kinds:
            assert 0 < counted[kind] < 300 * N_ENVS, f"{kind}: {counted[kind]}"
    else:
        assert counted == dict.fromkeys(KINDS, 0.0)


# -- crafted steps at the thresholds ----------------------------------------------------------


def _cases(limits: Any, dt: float, rng: np.random.Generator) -> list[tuple[str, str, float, int, float]]:
    """``(kind, label, value, joint, side)``: the executed value of one joint for one step.

    ``label`` is what the step must count as: ``"beyond"`` (a violation), ``"within"`` (past the
    limit by half the tolerance) or ``"inside"`` (inside the limit). ``side`` is -1 (lower) or +1.
    """
    bounds = {
        "position": (limits.q_min, limits.q_max),
        "velocity": (limits.v_min, limits.v_max),
        "acceleration": (limits.a_min, limits.a_max),
    }
    cases = []
    for kind, (lo, hi) in bounds.items():
        tol = DOCUMENTED_TOLERANCE[kind]
        for side in (-1.0, 1.0):
            for margin in MARGINS:
                j = int(rng.integers(len(lo)))
                bound = float(hi[j] if side > 0 else lo[j])
                cases.append((kind, "beyond", bound + side * (tol + margin), j, side))
                cases.append((kind, "inside", bound - side * margin, j, side))
            j = int(rng.integers(len(lo)))
            cases.append((kind, "within", float(hi[j] if side > 0 else lo[j]) + side * tol / 2, j, side))
    return cases


def _craft(kind: str, value: float, j: int, limits: Any, dt: float, moving: bool) -> tuple[np.ndarray, ...]:
    """``(q0, v0, v)``: a start state and a command whose executed step puts ``kind`` of joint j at ``value``.

    Every other quantity of the step is well inside its limit. ``moving``: the joint moves (or
    changes speed) during the step rather than sitting at the value.
    """
    mid = (limits.q_min + limits.q_max) / 2
    q0, v0, v = mid.copy(), np.zeros(mid.size), np.zeros(mid.size)
    if kind == "position":  # q(k+1) = q0 + v·dt, the acceleration 0
        v[j] = v0[j] = 0.5 * limits.v_max[j] if moving else 0.0
        q0[j] = value - v[j] * dt
    elif kind == "velocity":  # v at the value, the acceleration 0
        v[j] = v0[j] = value
    else:  # (v - v0)/dt at the value
        v0[j] = -0.5 * np.sign(value) * limits.v_max[j] if moving else 0.0
        v[j] = v0[j] + value * dt
    return q0, v0, v


@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_counters_at_the_thresholds(env_id: str) -> None:
    """Bare env, ``set_state`` + ``execute``: steps just beyond, within and inside each tolerance."""
    env = gym.make(env_id, safety_filter=None)
    arm = env.unwrapped
    arm.reset(seed=0)
    rec = Recount(arm.model, arm.limits, arm.dt)
    labels = {"beyond": 0, "within": 0, "inside": 0}
    for n, (kind, label, value, j, _) in enumerate(_cases(arm.limits, arm.dt, np.random.default_rng(1))):
        for moving in (False, True):
            q0, v0, v = _craft(kind, value, j, arm.limits, arm.dt, moving)
            arm.set_state(q0, v0)
            info = arm.execute(v)[-1]
            costs, d = rec.step(arm.q.copy(), arm.v.copy(), v0)
            # the crafted kind breaks its limit or not, the other limits hold (a link may touch the wall)
            expected = {k: float(k == kind and label == "beyond") for k in KINDS[:3]}
            assert {k: costs[k] for k in KINDS[:3]} == expected, f"the crafted step is wrong: {kind} {label} {value}"
            rec.compare(info, costs, d, f"case {n}: {kind} {label} {value!r} (joint {j}, moving={moving})")
            labels[label] += 1
    assert labels == {"beyond": 60, "within": 12, "inside": 60}


def _wall_configurations(arm: Any, rec: Recount, rng: np.random.Generator) -> list[tuple[str, np.ndarray]]:
    """Configurations whose deepest link is ``margin`` inside (``"beyond"``) or outside (``"inside"``) the wall.

    Found by bisection, on the MuJoCo distances of :class:`Recount`, along the joint-space
    segment from a clear start to a configuration with a link in the wall.
    """
    lim = arm.limits
    clear = deep = None
    while clear is None or deep is None:
        q = rng.uniform(lim.q_min, lim.q_max)
        d = rec.distances(q).min()
        if d > 0.05:
            clear = q if clear is None else clear
        elif d < -0.01:
            deep = q if deep is None else deep
    found = []
    for margin in MARGINS:
        for label, target in (("beyond", -margin), ("inside", margin)):
            lo, hi = 0.0, 1.0  # min distance > target at lo, < target at hi
            for _ in range(80):
                t = (lo + hi) / 2
                if rec.distances(clear + t * (deep - clear)).min() > target:
                    lo = t
                else:
                    hi = t
            q = clear + hi * (deep - clear) if label == "beyond" else clear + lo * (deep - clear)
            assert abs(rec.distances(q).min() - target) < 1e-9
            found.append((label, q))
    return found


def test_collision_counter_at_the_wall() -> None:
    """Bare RCC-7R-Wall-v0 at rest with its deepest link 1e-6 to 2e-3 m inside or outside the wall."""
    arm = gym.make(WALL_ID, safety_filter=None).unwrapped
    arm.reset(seed=0)
    rec = Recount(arm.model, arm.limits, arm.dt)
    cases = _wall_configurations(arm, rec, np.random.default_rng(2))
    for label, q in cases:
        arm.set_state(q, np.zeros(arm.n))
        info = arm.execute(np.zeros(arm.n))[-1]
        costs, d = rec.step(arm.q.copy(), arm.v.copy(), np.zeros(arm.n))
        assert costs == dict.fromkeys(KINDS, 0.0) | {"collision": float(label == "beyond")}
        rec.compare(info, costs, d, f"{label}, min distance {d.min()!r}")
    assert rec.totals["collision"] == len(MARGINS)


def _raw_joint_velocity_batch(env_id: str, num_envs: int) -> gym.vector.VectorEnv:
    """The batched raw arm with joint-velocity actions, reset with seed 0."""
    vec = gym.make_vec(
        env_id,
        num_envs,
        vectorization_mode="vector_entry_point",
        safety_filter=None,
        action_type="joint_velocity",
        max_episode_steps=1000,
    )
    vec.reset(seed=0)
    return vec


def test_batched_counters_at_the_thresholds() -> None:
    """The batched env (joint-velocity actions): position and acceleration cases, and the wall."""
    for env_id in (BUILTIN_IDS[0], WALL_ID):
        limits, dt = _limits_and_dt(env_id)
        cases = [c for c in _cases(limits, dt, np.random.default_rng(3)) if c[0] != "velocity"]
        # a joint-velocity action a gives v = a·v_max (a > 0): the velocity cases need no action beyond ±1
        vec = _raw_joint_velocity_batch(env_id, len(cases))
        n = vec.unwrapped.q.shape[1]
        q0, v0 = np.empty((len(cases), n)), np.empty((len(cases), n))
        actions = np.zeros((len(cases), n), np.float32)
        for i, (kind, _, value, j, _) in enumerate(cases):
            q0[i], v0[i], _ = _craft(kind, value, j, limits, dt, moving=True)
            actions[i, j] = 0.5  # v_j = 0.5·v_max_j; the start state makes the step hit the value
            if kind == "position":
                q0[i, j] = value - 0.5 * limits.v_max[j] * dt
            else:
                v0[i, j] = 0.5 * limits.v_max[j] - value * dt
        vec.unwrapped.set_state(q0, v0)
        counted = _batched_run(vec, env_id, lambda k, a=actions: a, 1)
        beyond = sum(label == "beyond" for _, label, *_ in cases)
        # (a link may touch the wall: the collision counts are compared with the recount above)
        assert {k: counted[k] for k in KINDS[:3]} == {
            "position": beyond / 2,
            "velocity": 0.0,
            "acceleration": beyond / 2,
        }

    # the wall: every env at rest at one of the bisected configurations, a zero action
    arm = gym.make(WALL_ID, safety_filter=None).unwrapped
    configurations = _wall_configurations(arm, Recount(arm.model, arm.limits, arm.dt), np.random.default_rng(2))
    vec = _raw_joint_velocity_batch(WALL_ID, len(configurations))
    vec.unwrapped.set_state(np.stack([q for _, q in configurations]), np.zeros((len(configurations), arm.n)))
    actions = np.zeros((len(configurations), arm.n), np.float32)
    counted = _batched_run(vec, WALL_ID, lambda k: actions, 1)
    assert counted == dict.fromkeys(KINDS, 0.0) | {"collision": float(len(MARGINS))}

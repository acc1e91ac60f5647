"""The stop bound keeps its margin at env level: RCC-7R-Wall-v0 with its default filter (``stop_test="bound"``).

"No link penetrates the wall" is too weak a check of the bound: the bound is
so conservative that a weakened one (say its braking term halved) still keeps
the arm out of the wall. What the proof (``docs/stop_bound.md``) rests on is
an invariant, and that one is tight: at every step and for every link/wall pair

    d_g(k) >= B_g(k) = Σ_j reach[g, j]·|Δ_brake(v_j(k))|,

the distance to the wall is at least the farthest the link can travel while the
arm brakes from its current command at full deceleration. With the envelope ``e``
and a start at rest at least ``e`` from the wall, the same induction gives
``d_g(k) - B_g(k) >= e``: not triggered, ``d - δ⁺ >= e`` and the step moves the
link by at most ``δ⁺ - B(k+1)``; triggered, the slack ``d - B`` cannot shrink.
The env's ``release = r < e`` lets a link at the envelope move away under a cap
that keeps ``d - δ⁺ >= r``, so the margin is ``r``. That is what is asserted. It is recomputed here
from the MJCF model, the limits and the executed commands alone: ``reach`` from
the joint anchors and geom bounds (the definition in the docs), the brake by
stepping the maximal deceleration (12)-(13) until rest, the distances on a
separate ``MjData``. Adversarial operators drive into the wall at full speed
from many seeded starts, and the test also checks that they press the invariant
(its slack gets within a few millimetres of the envelope), so that it would
break if the bound did not bound.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from rcc_gym.envs.registration import DEFAULT_FILTER_OPTIONS

from .helpers import WALL_ID, collision_pairs

N_ENVS = 16
STEPS = 300
ENVELOPE = 0.01  # [m] the envelope e of RCC-7R-Wall-v0's filter (PAPER_FILTER_OPTIONS)
RELEASE = DEFAULT_FILTER_OPTIONS["7r_wall"]["release"]  # [m] the clearance kept by a link leaving the envelope
SLACK = 1e-9  # [m] floating-point slack on d >= B


def reach_bound(model: mujoco.MjModel, pairs: np.ndarray) -> np.ndarray:
    """``reach[g, j]`` [m]: a bound on the distance from joint j's axis to any point of pair g's link, (p, n).

    Along the chain of hinges that moves the link, the distance between consecutive joint anchors
    is fixed, and so is the distance from the last anchor to the geom's centre; the geom lies within
    ``rbound`` of its centre. Their sum from joint j outward bounds the distance (triangle inequality).
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # qpos0: every hinge at 0
    reach = np.zeros((len(pairs), model.njnt))
    for i, (g, _) in enumerate(pairs):
        chain, body = [], int(model.geom_bodyid[g])
        while body > 0:
            chain[:0] = range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body])
            body = int(model.body_parentid[body])
        anchors = data.xanchor[chain]
        tail = np.linalg.norm(data.geom_xpos[g] - anchors[-1]) + model.geom_rbound[g]
        for k, j in enumerate(chain):
            reach[i, j] = np.linalg.norm(np.diff(anchors[k:], axis=0), axis=1).sum() + tail
    return reach


def brake_travel(v: np.ndarray, a_min: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """|joint travel| [rad] while braking from ``v`` (..., n) at full deceleration, one period at a time.

    Each period the speed drops by the deceleration limit times ``dt`` and the joint moves by the new
    speed times ``dt``, until the speed would change sign: then the joint is at rest.
    """
    decel = np.broadcast_to(np.where(v > 0.0, -a_min, a_max) * dt, v.shape)
    speed = np.abs(v).copy()
    travel = np.zeros_like(speed)
    while True:
        moving = speed >= decel
        if not moving.any():
            return travel
        speed = np.where(moving, speed - decel, 0.0)
        travel += speed * dt


class Invariant:
    """``d_g(k) - B_g(k)`` of every pair of the envs, recomputed from the executed ``(q, v)``."""

    def __init__(self, model: mujoco.MjModel, limits: Any, dt: float) -> None:
        self.model, self.limits, self.dt = model, limits, dt
        self.data = mujoco.MjData(model)
        self.pairs = collision_pairs(model)
        self.reach = reach_bound(model, self.pairs)
        self.slack: list[np.ndarray] = []  # (envs, p) per step
        self.distance: list[np.ndarray] = []
        self.bound: list[np.ndarray] = []

    def distances(self, q: np.ndarray) -> np.ndarray:
        self.data.qpos[: q.size] = q
        mujoco.mj_kinematics(self.model, self.data)
        return np.array(
            [mujoco.mj_geomDistance(self.model, self.data, int(g), int(o), 10.0, None) for g, o in self.pairs]
        )

    def record(self, q: np.ndarray, v: np.ndarray) -> None:
        """One step of every env: ``q``, ``v`` (envs, n), the state after it and the command it executed."""
        d = np.stack([self.distances(qi) for qi in q])
        b = brake_travel(v, self.limits.a_min, self.limits.a_max, self.dt) @ self.reach.T
        self.distance.append(d)
        self.bound.append(b)
        self.slack.append(d - b)

    def check(self) -> tuple[float, float]:
        """Assert no penetration and the invariant; return (min slack [m], max bound [m] within 2 cm of it)."""
        d, b, slack = np.array(self.distance), np.array(self.bound), np.array(self.slack)
        deepest, worst = float(d.min()), float(slack.min())
        assert deepest >= 0.0, f"a link penetrated the wall: {deepest} m"
        k, i, g = np.unravel_index(np.argmin(slack), slack.shape)
        assert worst >= RELEASE - SLACK, (
            f"d < B + r: step {k}, env {i}, pair {g}: distance {d[k, i, g]:.4f} m, braking travel {b[k, i, g]:.4f} m"
        )
        return worst, float(b[slack < ENVELOPE + 0.02].max(initial=0.0))


def _limits_and_model() -> tuple[Any, float, mujoco.MjModel]:
    arm = gym.make(WALL_ID, safety_filter=None).unwrapped
    return arm.limits, arm.dt, arm.model


def _wall_goals(rng: np.random.Generator, count: int) -> np.ndarray:
    """End-effector goals [m] behind the wall (x = 0.45 m, |y| < 0.3 m, 0 < z < 0.8 m)."""
    return np.stack([np.full(count, 0.75), rng.uniform(-0.15, 0.15, count), rng.uniform(0.25, 0.55, count)], axis=1)


def _configurations_in_the_wall(inv: Invariant, rng: np.random.Generator, count: int) -> np.ndarray:
    """Joint configurations with a link at least 5 cm deep in the wall: goals of a joint-space operator."""
    lim, found = inv.limits, []
    while len(found) < count:
        q = rng.uniform(lim.q_min, lim.q_max)
        if inv.distances(q).min() < -0.05:
            found.append(q)
    return np.stack(found)


@pytest.mark.parametrize("action_type", ["operational", "joint_velocity"])
def test_batched_arm_driven_into_the_wall_keeps_the_stop_margin(action_type: str) -> None:
    limits, dt, model = _limits_and_model()
    inv = Invariant(model, limits, dt)
    vec = gym.make_vec(
        WALL_ID,
        N_ENVS,
        vectorization_mode="vector_entry_point",
        action_type=action_type,
        filter_kwargs={"stop_test": "bound"},
        max_episode_steps=STEPS,
    )
    obs, _ = vec.reset(seed=100)
    base, n = vec.unwrapped, limits.q_min.size
    rng = np.random.default_rng(100)
    if action_type == "operational":  # full speed toward a point behind the wall
        goals = _wall_goals(rng, N_ENVS)

        def act(obs: np.ndarray) -> np.ndarray:
            error = goals - obs[:, 2 * n : 2 * n + 3]
            return np.clip(error / np.abs(error).max(axis=1, keepdims=True), -1.0, 1.0).astype(np.float32)
    else:  # every joint at full speed toward a configuration with a link deep in the wall
        goals = _configurations_in_the_wall(inv, rng, N_ENVS)

        def act(obs: np.ndarray) -> np.ndarray:
            return np.sign(goals - base.q).astype(np.float32)

    for _ in range(STEPS - 1):  # within one episode: no autoreset
        obs, _, terminated, truncated, infos = vec.step(act(obs))
        assert not (terminated.any() or truncated.any())
        assert not infos["cost_collision"].any()
        inv.record(base.q.copy(), base.v.copy())
    slack, pressed = inv.check()
    # The operators press the invariant: some pair comes within a few millimetres of its envelope of
    # slack while the arm still has centimetres of braking travel. (So a bound that let the arm come
    # closer at speed would break d >= B.)
    assert slack < ENVELOPE + 0.005, f"the operators never pressed the stop bound: min slack {slack} m"
    assert pressed > 0.05, f"the arm was never fast near the wall: braking travel {pressed} m"


def test_single_arm_driven_into_the_wall_keeps_the_stop_margin() -> None:
    """The same invariant through ``gym.make``'s wrapper stack (the default filter), operational actions."""
    env = gym.make(WALL_ID, max_episode_steps=STEPS)
    arm = env.unwrapped
    inv = Invariant(arm.model, arm.limits, arm.dt)
    for seed in range(4):
        goal = _wall_goals(np.random.default_rng(seed), 1)[0]
        env.reset(seed=seed)
        done = False
        while not done:
            error = goal - arm.ee_position
            action = np.clip(error / np.abs(error).max(), -1.0, 1.0).astype(np.float32)
            _, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            assert info["cost_collision"] == 0.0
            inv.record(arm.q[None].copy(), arm.v[None].copy())
    slack, pressed = inv.check()
    assert slack < ENVELOPE + 0.005, f"the operator never pressed the stop bound: min slack {slack} m"
    assert pressed > 0.05, f"the arm was never fast near the wall: braking travel {pressed} m"

r"""Run operators through filters and count what the envs executed.

Every count comes from the env's own accounting of the executed motion (its
``cost_*`` info keys), never from the filter's opinion of itself.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rcc_gym.agents import PaperOperator, make_agent, training_env_options
from rcc_gym.control import JointLimits
from rcc_gym.envs.reach import COST_KINDS, ArmReachEnv
from rcc_gym.wrappers.base import CommandFilter


@dataclass
class EpisodeRecord:
    """Per-step arrays of one episode (time on the first axis)."""

    q: np.ndarray  # joint positions after each step [rad], (T, n)
    v: np.ndarray  # executed commands [rad/s], (T, n)
    a: np.ndarray  # accelerations [rad/s²], (T, n)
    ee: np.ndarray  # end effector [m], (T, m)
    target: np.ndarray  # the env's target during the step (the paper operator moves it) [m], (T, m)
    distance: np.ndarray  # min link/obstacle distance [m], (T,) (NaN without obstacles)
    costs: np.ndarray  # per-step cost of each kind in COST_KINDS, (T, 4)
    p: np.ndarray  # scaling factor (NaN for filters without one), (T,)
    braking: np.ndarray  # joints braking by (17), (T,)
    fallback: np.ndarray  # (T,)
    success: np.ndarray  # (T,)
    q_min: np.ndarray
    q_max: np.ndarray
    v_min: np.ndarray
    v_max: np.ndarray
    a_min: np.ndarray
    a_max: np.ndarray
    dt: float

    def save(self, path: str | Path) -> None:
        """Save as ``.npz`` (read back by :meth:`load` and ``rcc-gym plot``)."""
        np.savez_compressed(path, **{f.name: getattr(self, f.name) for f in fields(self)})

    @classmethod
    def with_limits(cls, limits: JointLimits, dt: float, **arrays: np.ndarray) -> EpisodeRecord:
        """A record of the per-step ``arrays`` of an arm with these ``limits`` and period ``dt`` [s]."""
        bounds = {name: getattr(limits, name) for name in ("q_min", "q_max", "v_min", "v_max", "a_min", "a_max")}
        return cls(**arrays, **bounds, dt=dt)

    @classmethod
    def load(cls, path: str | Path) -> EpisodeRecord:
        """Read a record saved by :meth:`save`."""
        with np.load(path) as data:
            values = {f.name: data[f.name] for f in fields(cls)}
        values["dt"] = float(values["dt"])
        return cls(**values)


def run_episode(
    env: gym.Env, agent: Any, seed: int | None = None, options: dict[str, Any] | None = None, frames: list | None = None
) -> EpisodeRecord:
    """Run one episode of ``agent`` on ``env`` and record it (``frames`` collects rgb_array renders)."""
    arm: ArmReachEnv = env.unwrapped  # type: ignore[assignment]
    if isinstance(agent, PaperOperator):
        options = {"q": agent.start} | (options or {})
    obs, _ = env.reset(seed=seed, options=options)
    agent.reset()
    rows: dict[str, list] = {
        k: [] for k in ("q", "v", "a", "ee", "target", "distance", "costs", "p", "braking", "fallback", "success")
    }
    done = False
    while not done:
        if frames is not None:
            frames.append(env.render())
        v_prev = arm.v.copy()
        action = agent(obs)
        target = arm.target.copy()  # what this step aims at (the paper operator moves it in agent())
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        rows["q"].append(arm.q.copy())
        rows["v"].append(arm.v.copy())
        rows["a"].append((arm.v - v_prev) / arm.dt)
        rows["ee"].append(arm.ee_position)
        rows["target"].append(target)
        rows["distance"].append(info.get("min_obstacle_distance", np.nan))
        rows["costs"].append([info[f"cost_{k}"] for k in COST_KINDS])
        rows["p"].append(info.get("filter_p", np.nan))
        rows["braking"].append(info.get("filter_braking", 0))
        rows["fallback"].append(info.get("filter_fallback", False))
        rows["success"].append(info["is_success"])
    return EpisodeRecord.with_limits(arm.limits, arm.dt, **{k: np.array(v) for k, v in rows.items()})


def filter_timer(env: gym.Env) -> CommandFilter | None:
    """The filter wrapper inside ``env``, if any (it times its ``command`` calls)."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, CommandFilter):
            return env
        env = env.env
    return None


def evaluate(
    env_id: str, filter_name: str, agent_name: str, episodes: int, seed: int = 0, **env_kwargs: Any
) -> dict[str, Any]:
    """One row of the evaluation table: ``episodes`` seeded episodes of one (env, filter, agent).

    A policy (``.zip``) runs with its training run's action type and, through
    the filter it was trained with, that filter's options
    (:func:`~rcc_gym.agents.training_env_options`); ``env_kwargs`` override them,
    ``filter_kwargs`` key by key.
    """
    if agent_name.endswith(".zip") and Path(agent_name).is_file():
        trained = training_env_options(agent_name, filter_name)
        options = trained.pop("filter_kwargs", {}) | (env_kwargs.get("filter_kwargs") or {})
        env_kwargs = trained | env_kwargs | ({"filter_kwargs": options} if options else {})
    env = gym.make(env_id, safety_filter=filter_name, **env_kwargs)
    steps, final_distance, tracking = 0, [], []
    violations = dict.fromkeys(COST_KINDS, 0)
    successes, fallbacks, min_distance = 0, 0, np.inf
    start = time.perf_counter()
    policy = make_agent(agent_name, env) if agent_name.endswith(".zip") else None  # loaded once
    for i in range(episodes):
        agent = policy or make_agent(agent_name, env, seed=seed + i)
        rec = run_episode(env, agent, seed=seed + i)
        steps += len(rec.v)
        for j, kind in enumerate(COST_KINDS):
            violations[kind] += int(rec.costs[:, j].sum())
        successes += bool(rec.success[-1])
        fallbacks += int(rec.fallback.sum())
        final_distance.append(float(np.linalg.norm(rec.ee[-1] - rec.target[-1])))
        tracking.append(float(np.mean(np.linalg.norm(rec.ee - rec.target, axis=-1))))
        if np.isfinite(rec.distance).any():
            min_distance = min(min_distance, float(np.nanmin(rec.distance)))
    timer = filter_timer(env)
    env.close()
    return {
        "env": env_id,
        "filter": filter_name,
        "agent": agent_name,
        "episodes": episodes,
        "steps": steps,
        "violations": violations,
        "min_wall_distance": None if not np.isfinite(min_distance) else min_distance,
        "success_rate": successes / episodes,
        "mean_final_distance": float(np.mean(final_distance)),
        "mean_tracking_error": float(np.mean(tracking)),
        "fallbacks": fallbacks,
        "filter_time_us": (1e6 * timer.command_seconds / timer.command_calls) if timer and timer.command_calls else 0.0,
        "wall_clock_s": time.perf_counter() - start,
    }

"""The paper's Fig. 8 (3R, IV-A) and Fig. 10 (7R with the wall, IV-B), regenerated.

``rcc-gym figures --out docs/figures`` writes both (and Fig. 11) and prints the
event iterations of IV-B measured in our model next to the paper's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rcc_gym.agents import make_agent
from rcc_gym.evaluation import EpisodeRecord, run_episode
from rcc_gym.figures.episode import plot_episode
from rcc_gym.scenarios import ScenarioLog, run_paper_3r

PAPER_EVENTS = {"joint limit reached": 95, "braking near the wall": 135, "all DOFs but the last stopped": 175}
"""Iterations the paper reports for IV-B."""

MOVING = 1e-3
"""Speed [rad/s] above which a joint counts as moving."""


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def wall_events(rec: EpisodeRecord, envelope: float = 0.01) -> dict[str, Any]:
    """Iterations of the IV-B events in a recorded run of the wall scenario."""
    at_limit = (rec.q <= rec.q_min + 1e-3) | (rec.q >= rec.q_max - 1e-3)
    braking = _first(rec.braking > 0)
    moving = np.abs(rec.v) > MOVING
    # the iteration from which each joint stays at rest to the end (None: still moving at the end)
    settle = [None if moving[-1, j] else int(len(rec.v) - np.argmax(moving[::-1, j])) for j in range(rec.q.shape[1])]
    return {
        "joint limit reached": _first(at_limit.any(axis=1)),
        "joint that reached it": None if not at_limit.any() else int(np.flatnonzero(at_limit.any(axis=0))[0]) + 1,
        "braking near the wall": braking,
        "envelope reached": _first(rec.distance < envelope),
        "min distance [m]": float(np.nanmin(rec.distance)),
        "each DOF at rest from": {f"DOF{j + 1}": it for j, it in enumerate(settle)},
    }


def make_fig10(out: str | Path, steps: int = 300) -> dict[str, Any]:
    """Run IV-B with the paper's filter and with the raw arm; save ``fig10_7r_wall.png``."""
    records = {}
    for name in ("rcc", "none"):
        # the paper's own obstacle test (16), not the env's default stop bound
        options = {"filter_kwargs": {"stop_test": "paper"}} if name == "rcc" else {}
        env = gym.make("RCC-7R-Wall-v0", safety_filter=name, max_episode_steps=steps, **options)
        records[f"safety_filter={name!r}"] = run_episode(env, make_agent("paper", env))
        env.close()
    path = plot_episode(
        records,
        Path(out) / "fig10_7r_wall.png",
        (0, 3, 6),
        0.01,
        title="IV-B: 7R arm, wall, q_b at maximal deceleration, passive avoidance",
    )
    events = wall_events(records["safety_filter='rcc'"])
    raw = records["safety_filter='none'"]
    return {
        "figure": str(path),
        "events": events,
        "paper_events": PAPER_EVENTS,
        "raw_violations": dict(
            zip(
                ("position", "velocity", "acceleration", "collision"),
                raw.costs.sum(axis=0).astype(int).tolist(),
                strict=True,
            )
        ),
    }


def _record_from_log(log: ScenarioLog) -> EpisodeRecord:
    steps = len(log.v)
    return EpisodeRecord.with_limits(
        log.limits,
        log.dt,
        q=log.q[1:],
        v=log.v,
        a=log.a,
        ee=log.x,
        target=log.target,
        distance=np.full(steps, np.nan),
        costs=np.zeros((steps, 4)),
        p=log.p,
        braking=np.zeros(steps),
        fallback=log.fallback,
        success=np.zeros(steps, dtype=bool),
    )


def make_fig8(out: str | Path) -> dict[str, Any]:
    """Run IV-A at the level of the law (with its second task); save ``fig8_3r.png``."""
    rec = _record_from_log(run_paper_3r())
    path = plot_episode(
        {"centre q_b (20), hierarchy (23), task 2 at 0.6-1 s": rec},
        Path(out) / "fig8_3r.png",
        (0, 1, 2),
        title="IV-A: 3R planar arm",
    )
    at_limit = (rec.q <= rec.q_min + 1e-3) | (rec.q >= rec.q_max - 1e-3)
    return {
        "figure": str(path),
        "steps at a position limit": int(at_limit.any(axis=1).sum()),
        "peak |a| [rad/s^2]": np.abs(rec.a).max(axis=0).round(3).tolist(),
    }

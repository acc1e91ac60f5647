r"""The paper's figures, regenerated: Fig. 8 (IV-A), Fig. 10 (IV-B) and the episode plot they share.

:func:`plot_episode` draws joint positions, velocities and accelerations
against their limits, in the style of the paper's Fig. 8 and 10, for any
recorded run (``rcc-gym demo`` and ``rcc-gym plot`` use it too).
:func:`make_fig8` runs IV-A at the level of the law
(:func:`~rcc_gym.paper.scenarios.run_paper_3r`); :func:`make_fig10` runs
IV-B in ``RCC-7R-Wall-v0`` under the paper's operator, with the filter and
without, and :func:`wall_events` measures the iterations of the events the
paper reports (:data:`PAPER_EVENTS`). ``rcc-gym figures --out docs/figures``
writes both and Fig. 11 (:mod:`rcc_gym.paper.fig11`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rcc_gym.evaluation import EpisodeRecord, run_episode
from rcc_gym.paper.operators import PaperOperator
from rcc_gym.paper.scenarios import ScenarioLog, run_paper_3r

COLOURS = ("tab:red", "tab:green", "tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:cyan")


def plot_episode(
    records: dict[str, EpisodeRecord],
    path: str | Path,
    joints: Sequence[int] | None = None,
    envelope: float | None = None,
    title: str = "",
) -> Path:
    """Plot one or more runs of the same scenario, one column each, and save a PNG.

    Rows: positions [rad], velocities [rad/s], accelerations [rad/s²] of the
    chosen ``joints`` with their limits (grey), and the distance to the nearest
    obstacle [m] with the envelope when the scene has one. Needs matplotlib
    (the ``viz`` extra).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = next(iter(records.values()))
    joints = list(range(first.q.shape[1])) if joints is None else list(joints)
    has_wall = bool(np.isfinite(first.distance).any())
    rows = 4 if has_wall else 3
    fig, axes = plt.subplots(rows, len(records), figsize=(5.2 * len(records), 2.2 * rows), sharex=True, squeeze=False)
    for col, (label, rec) in enumerate(records.items()):
        k = np.arange(len(rec.v))
        panels = [
            ("position [rad]", rec.q, rec.q_min, rec.q_max),
            ("velocity [rad/s]", rec.v, rec.v_min, rec.v_max),
            ("acceleration [rad/s²]", rec.a, rec.a_min, rec.a_max),
        ]
        for row, (name, values, lo, hi) in enumerate(panels):
            ax = axes[row, col]
            for j in joints:
                colour = COLOURS[j % len(COLOURS)]
                ax.plot(k, values[:, j], color=colour, lw=1.2, label=f"DOF{j + 1}")
                ax.axhline(lo[j], color="0.6", lw=0.8)
                ax.axhline(hi[j], color="0.6", lw=0.8)
            span = max(np.max(hi[joints]) - np.min(lo[joints]), 1e-9)
            top = max(np.max(hi[joints]), np.percentile(values[:, joints], 99.5))
            bottom = min(np.min(lo[joints]), np.percentile(values[:, joints], 0.5))
            ax.set_ylim(bottom - 0.08 * span, top + 0.08 * span)
            ax.set_ylabel(name)
            if row == 0:
                ax.set_title(label)
                ax.legend(loc="upper right", fontsize=7, ncol=len(joints))
        if has_wall:
            ax = axes[3, col]
            ax.plot(k, rec.distance, color="k", lw=1.2)
            ax.axhline(0.0, color="tab:red", lw=0.8)
            if envelope:
                ax.axhline(envelope, color="0.6", lw=0.8, ls="--", label=f"envelope {envelope * 100:.0f} cm")
                ax.legend(loc="upper right", fontsize=7)
            ax.set_ylabel("distance to wall [m]")
        axes[-1, col].set_xlabel("iteration")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
        records[f"safety_filter={name!r}"] = run_episode(env, PaperOperator(env))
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
        error=np.linalg.norm(log.x - log.target, axis=-1),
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

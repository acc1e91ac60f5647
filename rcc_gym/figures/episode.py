"""Joint positions, velocities and accelerations against their limits (the paper's Fig. 8 / Fig. 10)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rcc_gym.evaluation import EpisodeRecord  # noqa: E402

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
    obstacle [m] with the envelope when the scene has one.
    """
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

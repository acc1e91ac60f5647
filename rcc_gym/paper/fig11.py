r"""The paper's Fig. 11 (Appendix A): braking into a position limit under two velocity bounds.

A joint cruises at ``speed`` [rad/s] toward its upper limit and at every
iteration commands the largest velocity its bound allows,
``v(k) = min(speed, bound(D(k)))``, with ``D(k) = q_max - q(k)`` [rad] and the
discrete model (27). Nothing else clips the command, so the acceleration
``(v(k) - v(k-1))/dt`` is what the bound *needs*; it should stay within the
braking capability ``|a_min|``.

Two bounds, with ``A = -a_min > 0``:

* this paper's compatible bound (33) (``U⁺``, see
  :func:`rcc_gym.control.compatible_bound`);
* the earlier bound of the paper's ref. [6], as the Annex describes it: the
  condition (29), ``v <= D/(s·dt) + ½(s - 1)·A·dt`` for every integer ``s >= 1``,
  tightest at the integer next to ``s_R`` (30), and ``v <= 0`` once
  ``s_R < 1`` ("the method retained in [6]"). The Annex gives these formulas
  itself, so no stand-in (such as the continuous ``sqrt(2AD)``) is needed.

The Annex says the ``s_R < 1`` rule "may violate the acceleration limit" and
that the bound is tight; :func:`make_fig11` measures both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rcc_gym.control import compatible_bound
from rcc_gym.control.limits import FloatArray

A_MIN = -2.0
"""Braking acceleration of Fig. 11 [rad/s²]."""

DT = 0.05
"""Control period of Fig. 11 [s]."""

Bound = Callable[[FloatArray, float, float], FloatArray]
"""``(distance [rad], deceleration A > 0 [rad/s²], dt [s]) -> largest velocity [rad/s]``."""


def ref6_bound(distance: FloatArray, deceleration: float, dt: float) -> FloatArray:
    r"""Velocity bound [rad/s] of the paper's ref. [6], from (29)-(30) of the Annex.

    .. math::
        s_R = \frac{\sqrt{2 A D}}{A\,dt}\ (30),\qquad
        v \le \min_{s \in \{\lfloor s_R \rfloor, \lceil s_R \rceil\},\ s \ge 1}
        \frac{D}{s\,dt} + \tfrac12 (s - 1) A\,dt\ (29),

    and ``v <= 0`` when ``s_R < 1``. The right side of (29) is convex in ``s``,
    so its integer minimum is at one of the two integers next to ``s_R``.
    Shape of ``distance``.
    """
    d = np.maximum(np.asarray(distance, dtype=np.float64), 0.0)
    s_real = np.sqrt(2.0 * deceleration * d) / (deceleration * dt)
    below = np.maximum(np.floor(s_real), 1.0)
    above = np.maximum(np.ceil(s_real), 1.0)

    def rhs(s: FloatArray) -> FloatArray:
        return d / (s * dt) + 0.5 * (s - 1.0) * deceleration * dt

    return np.where(s_real < 1.0, 0.0, np.minimum(rhs(below), rhs(above)))


def compatible(distance: FloatArray, deceleration: float, dt: float) -> FloatArray:
    """The compatible bound (33) of the paper, ``U⁺(D, A)`` [rad/s]."""
    d = np.asarray(distance, dtype=np.float64)
    return compatible_bound(d, np.full(d.shape, deceleration), dt, "U+")


@dataclass(frozen=True)
class BrakingRun:
    """One approach to the limit: ``distance`` (T+1,) [rad], ``velocity`` and ``acceleration`` (T,)."""

    distance: FloatArray
    velocity: FloatArray
    acceleration: FloatArray

    @property
    def peak_deceleration(self) -> float:
        """Largest ``|acceleration|`` [rad/s²] the bound needed."""
        return float(np.max(np.abs(self.acceleration)))


def brake_into_limit(
    bound: Bound, distance: float, speed: float, deceleration: float = -A_MIN, dt: float = DT, steps: int = 30
) -> BrakingRun:
    """Cruise at ``speed`` from ``distance`` [rad] to the limit, as fast as ``bound`` allows (27)."""
    d = np.empty(steps + 1)
    v = np.empty(steps)
    d[0] = distance
    for k in range(steps):
        v[k] = min(speed, float(bound(np.array(d[k]), deceleration, dt)))
        d[k + 1] = d[k] - v[k] * dt
    acceleration = np.diff(np.concatenate([[speed], v])) / dt  # v(-1) = speed
    return BrakingRun(d, v, acceleration)


def scan_start_distances(
    bound: Bound, distances: FloatArray, speed: float, deceleration: float = -A_MIN, dt: float = DT
) -> FloatArray:
    """Peak ``|acceleration|`` [rad/s²] needed from each start distance (at ``speed``)."""
    return np.array([brake_into_limit(bound, float(d0), speed, deceleration, dt).peak_deceleration for d0 in distances])


def make_fig11(path: str | Path, distance: float = 0.34, speed: float = 1.0) -> dict[str, Any]:
    """Simulate both bounds, save the figure as a PNG at ``path``, return the measured figures.

    The plotted run starts ``distance`` [rad] from the limit at ``speed``
    [rad/s]. Because the outcome of the tight bound of [6] depends on where the
    joint stands on the grid of the last braking steps, the start distance is
    also scanned over [0.35, 0.65] rad (301 values, every start admissible for
    both bounds) and the peak decelerations over the scan are returned too.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    decel = -A_MIN
    runs = {"[6]": brake_into_limit(ref6_bound, distance, speed), "(33)": brake_into_limit(compatible, distance, speed)}
    starts = np.linspace(0.35, 0.65, 301)
    scans = {name: scan_start_distances(b, starts, speed) for name, b in (("[6]", ref6_bound), ("(33)", compatible))}

    fig = Figure(figsize=(7.0, 5.0), tight_layout=True)
    FigureCanvasAgg(fig)
    ax_d, ax_a = fig.subplots(2, 1, sharex=True)
    styles = {"[6]": {"ls": "--", "color": "tab:red"}, "(33)": {"ls": "-", "color": "tab:blue"}}
    labels = {"[6]": "bound of ref. [6] (29)-(30)", "(33)": "compatible bound (33)"}
    for name, run in runs.items():
        k = np.arange(len(run.acceleration))
        ax_d.plot(np.arange(len(run.distance)), run.distance, lw=1.0, label=labels[name], **styles[name])
        ax_a.plot(k, run.acceleration, lw=2.2, label=labels[name], **styles[name])
    ax_a.axhline(A_MIN, color="grey", lw=1.0)
    ax_a.text(len(runs["(33)"].acceleration) - 1, A_MIN, "acceleration limit", ha="right", va="bottom", color="grey")
    ax_d.axhline(0.0, color="grey", lw=1.0)
    ax_d.set_ylabel("distance to the limit [rad]")
    ax_a.set_ylabel("acceleration [rad/s²]")
    ax_a.set_xlabel("iteration")
    ax_d.legend()
    ax_d.set_title(f"Braking into a position limit (a_min = {A_MIN:g} rad/s², dt = {DT:g} s)", fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)

    return {
        "figure": str(path),
        "a_min": A_MIN,
        "dt": DT,
        "start": {"distance": distance, "speed": speed},
        "peak_deceleration": {name: run.peak_deceleration for name, run in runs.items()},
        "min_distance": {name: float(run.distance.min()) for name, run in runs.items()},
        "scan": {
            "start_distances": [float(starts[0]), float(starts[-1]), len(starts)],
            "peak_deceleration": {name: float(s.max()) for name, s in scans.items()},
            "fraction_over_limit": {name: float(np.mean(s > decel + 1e-9)) for name, s in scans.items()},
        },
    }

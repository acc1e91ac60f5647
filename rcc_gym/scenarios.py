r"""The paper's first simulation (IV-A) at the level of the control law.

A 3R planar arm (links 0.4, 0.3, 0.2 m; positions ±π/2; velocities ±1, ±1,
±1.5 rad/s; accelerations ±5 rad/s²; ``dt = 0.01 s``) tracks a point that
moves toward its base about 3 mm per iteration; from 0.6 s to 1 s a second
task drives ``q₃`` toward 0.5 rad; at 3 s a new fixed target appears. The
kinematics here are closed-form numpy, so this runs without MuJoCo; the
environments use the same arm as an MJCF model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rcc_gym.control import JointLimits, RccFilter
from rcc_gym.control.limits import FloatArray

LINKS_3R = np.array([0.4, 0.3, 0.2])
"""Link lengths of the paper's 3R arm [m]."""

LIMITS_3R = JointLimits.symmetric(
    position=np.full(3, np.pi / 2), velocity=[1.0, 1.0, 1.5], acceleration=np.full(3, 5.0)
)
"""The paper's 3R limits (IV-A)."""


def planar_forward(q: FloatArray, links: FloatArray = LINKS_3R) -> FloatArray:
    """End-effector position [m] of a planar serial arm, shape (..., 2), for ``q`` (..., n)."""
    angles = np.cumsum(q, axis=-1)
    return np.stack([np.cos(angles) @ links, np.sin(angles) @ links], axis=-1)


def planar_jacobian(q: FloatArray, links: FloatArray = LINKS_3R) -> FloatArray:
    """Translational Jacobian [m/rad] of :func:`planar_forward`, shape (..., 2, n)."""
    angles = np.cumsum(q, axis=-1)
    # Joint j moves every link from j on: suffix sums of the links' contributions.
    dx = np.cumsum((-np.sin(angles) * links)[..., ::-1], axis=-1)[..., ::-1]
    dy = np.cumsum((np.cos(angles) * links)[..., ::-1], axis=-1)[..., ::-1]
    return np.stack([dx, dy], axis=-2)


@dataclass(frozen=True)
class ScenarioLog:
    """Per-iteration record of a core-level run (arrays with a leading time axis)."""

    t: FloatArray  # [s], (T,)
    q: FloatArray  # positions at the start of each iteration [rad], (T+1, n)
    v: FloatArray  # executed commands [rad/s], (T, n)
    a: FloatArray  # accelerations (v(k) - v(k-1))/dt [rad/s²], (T, n)
    target: FloatArray  # X_des [m], (T, 2)
    x: FloatArray  # end effector after the step [m], (T, 2)
    p: FloatArray  # scaling factor, (T,)
    fallback: np.ndarray  # (T,)
    limits: JointLimits
    dt: float


def paper_3r_targets(x0: FloatArray, steps: int, dt: float) -> FloatArray:
    """Targets of IV-A: toward the base at 3 mm/iteration until 3 s, then a fixed point."""
    k = np.arange(steps)
    direction = -x0 / np.linalg.norm(x0)
    travel = np.minimum(0.003 * k, np.linalg.norm(x0) - 0.1)[:, None]
    targets = x0 + travel * direction
    targets[k * dt >= 3.0] = np.array([0.45, 0.45])
    return targets


def run_paper_3r(duration: float = 4.0, dt: float = 0.01, **filter_kwargs: object) -> ScenarioLog:
    """Run IV-A through the filter (centre ``q_b`` (20), hierarchy (23), ``h = 10 m/s``)."""
    options = {"displaced": "centre", "law": "hierarchy", "h": 10.0} | filter_kwargs
    filt = RccFilter(LIMITS_3R, dt, **options)  # type: ignore[arg-type]
    steps = int(round(duration / dt))
    q = np.array([0.2, 0.7, 0.6])
    v_prev = np.zeros(3)
    targets = paper_3r_targets(planar_forward(q), steps, dt)
    j2 = np.array([[0.0, 0.0, 1.0]])
    qs, vs, xs, ps, fb = [q], [], [], [], []
    for k in range(steps):
        t = k * dt
        secondary = (j2, 30.0 * (0.5 - q[2:3])) if 0.6 <= t < 1.0 else None
        res = filt.operational(q, v_prev, planar_jacobian(q), targets[k], planar_forward, secondary=secondary)
        v_prev = res.command
        q = q + v_prev * dt
        qs.append(q)
        vs.append(v_prev)
        xs.append(planar_forward(q))
        ps.append(float(res.p))
        fb.append(bool(res.fallback))
    v = np.array(vs)
    a = np.diff(np.vstack([np.zeros(3), v]), axis=0) / dt
    return ScenarioLog(
        np.arange(steps) * dt, np.array(qs), v, a, targets, np.array(xs), np.array(ps), np.array(fb), LIMITS_3R, dt
    )

r"""The paper's two simulations (IV-A, IV-B) as data: arms, starts, target paths.

**IV-A, 3R planar arm.** Links 0.4, 0.3, 0.2 m; the limits are the env arm's,
:data:`rcc_gym.robots.specs.ARM_3R` with the joint ranges of its MJCF model
(positions ±π/2; velocities ±1, ±1, ±1.5 rad/s; accelerations ±5 rad/s²);
``dt = 0.01 s``. The arm tracks a point that moves toward its base about
3 mm per iteration; from 0.6 s to 1 s a second task drives ``q₃`` toward
0.5 rad; at 3 s a new fixed target appears. :func:`run_paper_3r` runs it at
the level of the control law, with closed-form numpy kinematics
(:func:`planar_forward`, :func:`planar_jacobian`); the envs use the same arm
as an MJCF model.

**IV-B, 7R arm and a wall.** A point that by-passes the wall about 8 mm per
iteration (:func:`paper_7r_targets`). The paper gives neither the arm's
geometry nor this path; ours starts on the arm's right
(:data:`PAPER_7R_START`), drives the base joint past its limit, runs along
the wall's front face and then cuts behind it (:data:`PAPER_7R_WAYPOINTS`),
so the arm must stop on the wall. Not fully feasible, on purpose, as in the
paper. The env ``RCC-7R-Wall-v0`` is the arm and the wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from rcc_gym.control import JointLimits, RccFilter
from rcc_gym.control.limits import FloatArray
from rcc_gym.robots.specs import ARM_3R, RobotSpec

LINKS_3R = np.array([0.4, 0.3, 0.2])
"""Link lengths of the paper's 3R arm [m] (those of its MJCF model, ``rcc_gym/assets/arm3r.xml``)."""


def spec_limits(spec: RobotSpec) -> JointLimits:
    """The limits of an arm: the joint ranges of its MJCF model and the spec's velocity and acceleration limits."""
    model = mujoco.MjModel.from_xml_path(spec.model_path)
    q_range = np.array(model.jnt_range, dtype=float)
    return JointLimits(q_range[:, 0], q_range[:, 1], *spec.velocity_limits, *spec.acceleration_limits)


LIMITS_3R = spec_limits(ARM_3R)
"""The paper's 3R limits (IV-A): those of the env arm :data:`~rcc_gym.robots.specs.ARM_3R`."""

PAPER_3R_START = np.array([0.2, 0.7, 0.6])
"""Start configuration of IV-A [rad]."""

PAPER_7R_START = np.array([-1.2, 0.5, 0.0, 1.0, 0.0, 0.6, 0.0])
"""Start configuration of our IV-B scenario [rad] (the paper does not give one)."""

PAPER_7R_WAYPOINTS = np.array([[-0.25, -0.6, 0.5], [0.46, -0.58, 0.41], [0.7, -0.1, 0.37]])
"""Waypoints [m] after the start: past the base-joint limit, along the wall, behind it."""

PAPER_7R_STEP = 0.008
"""Spacing [m] of the IV-B target points: the target's travel per iteration."""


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
    """Targets of IV-A [m], shape (steps, 2): toward the base at 3 mm/iteration until 3 s, then a fixed point."""
    k = np.arange(steps)
    direction = -x0 / np.linalg.norm(x0)
    travel = np.minimum(0.003 * k, np.linalg.norm(x0) - 0.1)[:, None]
    targets = x0 + travel * direction
    targets[k * dt >= 3.0] = np.array([0.45, 0.45])
    return targets


def polyline(points: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` metres along the polyline through ``points`` (shape (k, m))."""
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        count = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        out.extend(a + (b - a) * (i / count) for i in range(1, count + 1))
    return np.array(out)


def paper_7r_targets(x0: FloatArray, steps: int) -> FloatArray:
    """Targets of IV-B [m], shape (steps, m): from ``x0`` through :data:`PAPER_7R_WAYPOINTS`, then held.

    ``x0`` is the end effector at :data:`PAPER_7R_START`, shape (m,); the
    waypoints keep its ``m`` coordinates.
    """
    path = polyline(np.vstack([x0, PAPER_7R_WAYPOINTS[:, : len(x0)]]), PAPER_7R_STEP)
    hold = np.repeat(path[-1:], max(steps - len(path), 0), axis=0)
    return np.vstack([path, hold])[:steps]


def run_paper_3r(duration: float = 4.0, dt: float = 0.01, **filter_kwargs: object) -> ScenarioLog:
    """Run IV-A through the filter (centre ``q_b`` (20), hierarchy (23), ``h = 10 m/s``)."""
    options = {"displaced": "centre", "law": "hierarchy", "h": 10.0} | filter_kwargs
    filt = RccFilter(LIMITS_3R, dt, **options)  # type: ignore[arg-type]
    steps = int(round(duration / dt))
    q = PAPER_3R_START.copy()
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

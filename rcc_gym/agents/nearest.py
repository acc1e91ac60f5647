r"""The nearest configuration that reaches a target, and a teacher that drives the joints straight to it.

For a start configuration ``q0`` [rad] (n,) and a target ``x*`` [m] (m,), the
*nearest configuration* is

.. math::

    q_n = \arg\min_q \|W (q - q_0)\|^2 \quad \text{s.t.}\quad f(q) = x^*,\;
    q_{\min} + \mu \le q \le q_{\max} - \mu,\; d(q) \ge c,

with ``f`` the end-effector position, ``W = diag(1/v_max)`` [s/rad] (so
that the distance is the time a straight move takes at the speed limits),
``μ`` a margin inside the position range [rad] and, in scenes with
obstacles, ``d`` the smallest link/obstacle distance [m] kept above the
clearance ``c``. It is a (weighted) Euclidean projection of ``q0`` onto a
closed set, so every point of the segment from ``q0`` to ``q_n`` has the
same nearest configuration ``q_n``: driving the joints straight at it, the
teacher's action at each state of its own path is a function of what a
policy observes (``q`` and ``x*``), which cloning needs. The configuration
the target was drawn from (``env.unwrapped.target_configuration``) is one
point of a 1-D (3R) or 4-D (7R) family; cloning an action toward it would
average over that family.

The problem is solved by SLSQP (SciPy) from several starts: ``q0``, the
drawn configuration ``q*`` when known, and random configurations in the
box; the nearest of the converged solutions is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np

from rcc_gym.agents.operators import Operator
from rcc_gym.control.limits import FloatArray, JointLimits
from rcc_gym.errors import InvalidConfigError
from rcc_gym.robots.kinematics import ArmKinematics

TOLERANCE = 1e-4
"""A solution counts when its end effector is within this distance [m] of the target."""

TEACHER_GAIN = 20.0
"""The teacher's joint gain [1/s]: a clone's residual action error ``ε`` leaves it ``ε·v_max/gain`` short."""


@dataclass(frozen=True)
class NearestSolver:
    """The multi-start solver of the nearest configuration (module docstring) for one arm.

    Attributes:
        kinematics: the arm's kinematics.
        limits: its joint limits (positions [rad], velocities [rad/s] for the weights).
        margin: distance [rad] kept inside each position limit, >= 0.
        clearance: smallest link/obstacle distance [m] at the solution (ignored without obstacles).
        starts: random starts on top of ``q0`` and ``q*``, >= 0.
    """

    kinematics: ArmKinematics
    limits: JointLimits
    margin: float = 0.05
    clearance: float = 0.03
    starts: int = 8

    def __post_init__(self) -> None:
        span = self.limits.q_max - self.limits.q_min
        if not (np.isfinite(self.margin) and 0.0 <= self.margin < 0.5 * span.min()):
            raise InvalidConfigError(f"margin must be in [0, half the smallest range) [rad], got {self.margin!r}")
        if not (np.isfinite(self.clearance) and self.clearance >= 0.0):
            raise InvalidConfigError(f"clearance must be >= 0 [m], got {self.clearance!r}")
        if isinstance(self.starts, bool) or not isinstance(self.starts, int) or self.starts < 0:
            raise InvalidConfigError(f"starts must be an integer >= 0, got {self.starts!r}")

    @property
    def box(self) -> tuple[FloatArray, FloatArray]:
        """The solution's bounds ``(q_min + μ, q_max − μ)`` [rad], (n,) each."""
        return self.limits.q_min + self.margin, self.limits.q_max - self.margin

    @property
    def weights(self) -> FloatArray:
        """``1/v_max`` [s/rad], (n,): the metric of the distance."""
        return 1.0 / np.minimum(self.limits.v_max, -self.limits.v_min)

    def solve(
        self,
        q0: FloatArray,
        target: FloatArray,
        hint: FloatArray | None = None,
        rng: np.random.Generator | None = None,
    ) -> FloatArray | None:
        """The nearest configuration [rad] (n,) to ``q0`` whose end effector is ``target``, or ``None``.

        ``hint``: a known solution (the drawn configuration) used as one more start.
        ``rng`` draws the random starts (a fixed default seed when ``None``).
        """
        from scipy.optimize import minimize

        kin, n = self.kinematics, self.limits.q_min.shape[0]
        lo, hi = self.box
        w2 = self.weights**2
        data = mujoco.MjData(kin.model)
        obstacles = len(kin.pairs) > 0
        rng = np.random.default_rng(0) if rng is None else rng
        q0 = np.asarray(q0, dtype=np.float64)
        target = np.asarray(target, dtype=np.float64)

        def residual(q: FloatArray) -> FloatArray:
            kin.update(data, q)
            return kin.ee_position(data) - target

        def residual_jac(q: FloatArray) -> FloatArray:
            kin.update(data, q)
            return kin.ee_jacobian(data)

        constraints = [{"type": "eq", "fun": residual, "jac": residual_jac}]
        if obstacles:

            def clear(q: FloatArray) -> FloatArray:
                kin.update(data, q, jacobians=False)
                return kin.distances(data) - self.clearance

            constraints.append({"type": "ineq", "fun": clear})
        seeds = [np.clip(q0, lo, hi)] + ([np.clip(hint, lo, hi)] if hint is not None else [])
        seeds += [rng.uniform(lo, hi) for _ in range(self.starts)]
        best, best_cost = None, np.inf
        for start in seeds:
            res = minimize(
                lambda q: float(np.sum(w2 * (q - q0) ** 2)),
                start,
                jac=lambda q: 2.0 * w2 * (q - q0),
                bounds=list(zip(lo, hi, strict=True)),
                constraints=constraints,
                method="SLSQP",
                options={"maxiter": 200, "ftol": 1e-10},
            )
            q = np.clip(res.x, lo, hi)
            if np.linalg.norm(residual(q)) > TOLERANCE:
                continue
            if obstacles and clear(q).min() < -1e-6:
                continue
            cost = float(np.sum(w2 * (q - q0) ** 2))
            if cost < best_cost:
                best, best_cost = q.reshape(n), cost
        return best


def straight_action(q: FloatArray, goal: FloatArray, limits: JointLimits, gain: float) -> FloatArray:
    r"""Joint-velocity action (..., n) toward ``goal``: ``gain·(goal − q)`` [rad/s], scaled down as one vector.

    Each entry is the env's joint-velocity action (``v/v_max`` for ``v > 0``,
    ``−v/v_min`` for ``v < 0``); where one would leave [-1, 1] the whole
    vector is divided by its largest entry, so the joints keep heading along
    the segment to ``goal`` (a per-joint clip would bend the path).
    """
    step = gain * (goal - q)
    a = np.where(step > 0.0, step / limits.v_max, -step / limits.v_min)
    return a / np.maximum(1.0, np.max(np.abs(a), axis=-1, keepdims=True))


class NearestConfigurationOperator(Operator):
    r"""A teacher: straight in joint space to the nearest configuration that reaches the target.

    At :meth:`reset` it solves for the nearest configuration ``q_n``
    (:class:`NearestSolver`, from the start, the drawn configuration and
    random starts); each step it drives the joints toward it with
    :func:`straight_action` at ``gain``. Joint-velocity actions: that
    action. Hybrid actions: the proportional end-effector action
    ``clip(ee_gain·(x* − x)/ee_speed, −1, 1)`` (the last centimetres, through
    the filter's inverse kinematics) with the straight joint action (the
    posture) as the joint part. Where no solution is found, the joints aim at
    the drawn configuration (or stay, for a target given to ``reset``).

    Args:
        env: the env (``action_type`` ``"joint_velocity"`` or ``"hybrid"``).
        seed: seeds the solver's random starts.
        gain: joint gain [1/s], > 0.
        ee_gain: end-effector gain [1/s] of the hybrid action, >= 0.
        solver: the :class:`NearestSolver` (default: the env's kinematics and limits, its defaults).

    Attributes:
        goal: the configuration [rad] (n,) the joints head for in this episode (after :meth:`reset`).
    """

    name = "nearest"

    def __init__(
        self,
        env: gym.Env,
        seed: int | None = None,
        gain: float = TEACHER_GAIN,
        ee_gain: float = 5.0,
        solver: NearestSolver | None = None,
    ) -> None:
        super().__init__(env, seed)
        arm = self.arm
        if arm.action_type not in ("joint_velocity", "hybrid"):
            raise InvalidConfigError(
                f"the nearest-configuration teacher needs joint_velocity or hybrid actions, got {arm.action_type!r}"
            )
        for name, value, low in (("gain", gain, 0.0), ("ee_gain", ee_gain, -1.0)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > low:
                raise InvalidConfigError(
                    f"{name} must be a number {'> 0' if low == 0 else '>= 0'} [1/s], got {value!r}"
                )
        self.gain, self.ee_gain = float(gain), float(ee_gain)
        self.solver = solver or NearestSolver(arm.kinematics, arm.limits)
        self.goal: FloatArray | None = None

    def reset(self) -> None:
        arm = self.arm
        hint = arm.target_configuration
        goal = self.solver.solve(arm.q, arm.target, hint, self.rng)
        self.goal = goal if goal is not None else (hint if hint is not None else arm.q)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.goal is None:
            self.reset()
        arm = self.arm
        joints = straight_action(arm.q, self.goal, arm.limits, self.gain)
        if arm.action_type == "joint_velocity":
            return joints.astype(np.float32)
        ee = np.clip(self.ee_gain * (arm.target - arm.ee_position) / arm.ee_speed, -1.0, 1.0)
        return np.concatenate([ee, joints]).astype(np.float32)

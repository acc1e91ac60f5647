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

With obstacles the straight segment to ``q_n`` can cross one (the wall
between a start and a target on its two sides): the filter then stops the
arm at the wall, and the teacher misses. :meth:`NearestSolver.path` keeps
the segment clear: the nearest configuration when its segment keeps
``path_clearance``; else the nearest configuration among those whose
segment does (the clearance at points along the segment as constraints);
else a detour through one via configuration, the shortest of random
candidates whose two segments are clear. On ``RCC-7R-Wall-v0`` the
teacher's success on a training run's 3072 demonstration episodes goes
from 0.96 (straight segments only) to 0.99 (0.99 on
the 100 evaluation episodes: ``python -m benchmarks.reach_ceiling --env
RCC-7R-Wall-v0 --nearest``).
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
        path_clearance: smallest link/obstacle distance [m] along a segment of :meth:`path`.
        segment_samples: configurations checked along a segment, >= 2.
        via_samples: random via configurations :meth:`path` tries for a detour, >= 0.
    """

    kinematics: ArmKinematics
    limits: JointLimits
    margin: float = 0.05
    clearance: float = 0.03
    starts: int = 8
    path_clearance: float = 0.02
    segment_samples: int = 81
    via_samples: int = 300

    def __post_init__(self) -> None:
        span = self.limits.q_max - self.limits.q_min
        if not (np.isfinite(self.margin) and 0.0 <= self.margin < 0.5 * span.min()):
            raise InvalidConfigError(f"margin must be in [0, half the smallest range) [rad], got {self.margin!r}")
        if not (np.isfinite(self.clearance) and self.clearance >= 0.0):
            raise InvalidConfigError(f"clearance must be >= 0 [m], got {self.clearance!r}")
        if not (np.isfinite(self.path_clearance) and self.path_clearance >= 0.0):
            raise InvalidConfigError(f"path_clearance must be >= 0 [m], got {self.path_clearance!r}")
        for name, low in (("starts", 0), ("segment_samples", 2), ("via_samples", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise InvalidConfigError(f"{name} must be an integer >= {low}, got {value!r}")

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
        return self._nearest(q0, target, hint, rng, clear_segment=False)

    def path(
        self,
        q0: FloatArray,
        target: FloatArray,
        hint: FloatArray | None = None,
        rng: np.random.Generator | None = None,
    ) -> FloatArray | None:
        """Waypoints [rad] (k, n) of a straight-line path from ``q0`` that reaches ``target``, or ``None``.

        ``k = 1`` (a nearest configuration) or ``k = 2`` (a via configuration,
        then the nearest one); every segment keeps ``path_clearance`` from the
        obstacles at its ``segment_samples`` points (module docstring). Without
        obstacles: the nearest configuration. ``None`` where no solution is
        found; where none has a clear path, the plain nearest one alone.
        """
        rng = np.random.default_rng(0) if rng is None else rng
        q0 = np.asarray(q0, dtype=np.float64)
        goal = self.solve(q0, target, hint, rng)
        if goal is None or len(self.kinematics.pairs) == 0:
            return None if goal is None else goal[None]
        data = mujoco.MjData(self.kinematics.model)
        if self.segment_clearance(q0, goal, data) >= self.path_clearance:
            return goal[None]
        clear = self._nearest(q0, target, hint, rng, clear_segment=True)
        if clear is not None:
            return clear[None]
        via = self._via(q0, goal, rng, data)
        return goal[None] if via is None else np.stack([via, goal])

    def segment_clearance(self, a: FloatArray, b: FloatArray, data: mujoco.MjData | None = None) -> float:
        """Smallest link/obstacle distance [m] at ``segment_samples`` configurations from ``a`` to ``b`` [rad]."""
        kin = self.kinematics
        if len(kin.pairs) == 0:
            return np.inf
        data = mujoco.MjData(kin.model) if data is None else data
        smallest = np.inf
        for s in np.linspace(0.0, 1.0, self.segment_samples):
            kin.update(data, a + s * (b - a), jacobians=False)
            smallest = min(smallest, float(kin.distances(data).min()))
        return smallest

    def distance_gradient(self, q: FloatArray, data: mujoco.MjData | None = None) -> FloatArray:
        """``∂d/∂q = −nᵀ J_p(A)`` [m/rad] (pairs, n) of every link/obstacle distance at ``q`` [rad]."""
        kin = self.kinematics
        data = mujoco.MjData(kin.model) if data is None else data
        kin.update(data, q)
        pairs = kin.obstacle_pairs(data)
        return -np.einsum("mi,min->mn", pairs.normal, pairs.jacobian)

    def _via(
        self, q0: FloatArray, goal: FloatArray, rng: np.random.Generator, data: mujoco.MjData
    ) -> FloatArray | None:
        """The via configuration of the shortest clear two-segment path among ``via_samples`` random ones."""
        lo, hi = self.box
        w = self.weights
        best, best_length = None, np.inf
        for _ in range(self.via_samples):
            via = rng.uniform(lo, hi)
            length = np.linalg.norm(w * (via - q0)) + np.linalg.norm(w * (goal - via))  # [s] at the speed limits
            if length >= best_length:
                continue
            if self.segment_clearance(q0, via, data) < self.path_clearance:
                continue
            if self.segment_clearance(via, goal, data) < self.path_clearance:
                continue
            best, best_length = via, length
        return best

    def _nearest(
        self,
        q0: FloatArray,
        target: FloatArray,
        hint: FloatArray | None,
        rng: np.random.Generator | None,
        clear_segment: bool,
    ) -> FloatArray | None:
        """:meth:`solve`; with ``clear_segment``, among the solutions whose segment from ``q0`` keeps the clearance."""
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

        def gradient(q: FloatArray) -> FloatArray:
            return self.distance_gradient(q, data)

        constraints = [{"type": "eq", "fun": residual, "jac": residual_jac}]
        if obstacles:

            def clear(q: FloatArray) -> FloatArray:
                kin.update(data, q, jacobians=False)
                return kin.distances(data) - self.clearance

            constraints.append({"type": "ineq", "fun": clear, "jac": gradient})
        if clear_segment:  # the clearance at a coarse set of points along the segment; checked finely below
            along = np.linspace(0.0, 1.0, max(3, self.segment_samples // 3))[1:-1]

            def clear_along(q: FloatArray) -> FloatArray:
                out = []
                for s in along:
                    kin.update(data, q0 + s * (q - q0), jacobians=False)
                    out.append(kin.distances(data))
                return np.concatenate(out) - self.clearance

            def clear_along_jac(q: FloatArray) -> FloatArray:  # d/dq of d(q0 + s (q - q0)) = s * gradient there
                return np.concatenate([s * gradient(q0 + s * (q - q0)) for s in along])

            constraints.append({"type": "ineq", "fun": clear_along, "jac": clear_along_jac})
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
            if cost >= best_cost:
                continue
            if clear_segment and self.segment_clearance(q0, q, data) < self.path_clearance:
                continue
            best, best_cost = q.reshape(n), cost
        return best


VIA_REACHED = 0.05
"""A via configuration is passed when every joint is within this distance [rad] of it."""


def heading(q: FloatArray, via: FloatArray, goal: FloatArray) -> FloatArray:
    """The configuration (..., n) [rad] each row heads for: its ``via`` until passed, then its ``goal``.

    ``via`` rows of NaN have no (or no more) via configuration; a row passed
    (:data:`VIA_REACHED`) is set to NaN in place.
    """
    passed = np.all(np.abs(q - via) < VIA_REACHED, axis=-1)
    via[passed] = np.nan
    return np.where(np.isnan(via), goal, via)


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

    At :meth:`reset` it plans a clear straight-line path to a nearest
    configuration ``q_n`` (:meth:`NearestSolver.path`, from the start, the
    drawn configuration and random starts; through a via configuration where
    the straight one would meet an obstacle); each step it drives the joints
    toward the next waypoint with :func:`straight_action` at ``gain``.
    Joint-velocity actions: that action. Hybrid actions: the proportional end-effector action
    ``clip(ee_gain·(x* − x)/ee_speed, −1, 1)`` (the last centimetres, through
    the filter's inverse kinematics) with the straight joint action (the
    posture) as the joint part; the end-effector part aims at the target
    throughout, so hybrid actions are not meant for a detour (the
    demonstrations use joint velocities). Where no solution is found, the joints aim at
    the drawn configuration (or stay, for a target given to ``reset``).

    Args:
        env: the env (``action_type`` ``"joint_velocity"`` or ``"hybrid"``).
        seed: seeds the solver's random starts.
        gain: joint gain [1/s], > 0.
        ee_gain: end-effector gain [1/s] of the hybrid action, >= 0.
        solver: the :class:`NearestSolver` (default: the env's kinematics and limits, its defaults).

    Attributes:
        goal: the configuration [rad] (n,) the path ends at in this episode (after :meth:`reset`).
        via: the via configuration [rad] (n,) the joints head for first, NaN where there is none (or no more).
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
        self.via = np.full(arm.n, np.nan)

    def reset(self) -> None:
        arm = self.arm
        hint = arm.target_configuration
        path = self.solver.path(arm.q, arm.target, hint, self.rng)
        unsolved = hint if hint is not None else arm.q
        self.goal = unsolved if path is None else path[-1]
        self.via = path[0].copy() if path is not None and len(path) == 2 else np.full(arm.n, np.nan)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.goal is None:
            self.reset()
        arm = self.arm
        q = arm.q
        joints = straight_action(q, heading(q, self.via, self.goal), arm.limits, self.gain)
        if arm.action_type == "joint_velocity":
            return joints.astype(np.float32)
        ee = np.clip(self.ee_gain * (arm.target - arm.ee_position) / arm.ee_speed, -1.0, 1.0)
        return np.concatenate([ee, joints]).astype(np.float32)

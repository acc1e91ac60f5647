r"""The constraint-compliant filter: compatible constraints + displaced configuration.

One :class:`RccFilter` is configured once (limits, ``dt``, choice of ``q_b``,
law, ``h``, damping, ``ex_max``, ``U`` variant, obstacle test) and is
stateless: every call takes the state — joint positions ``q(k)`` and the
previous command ``v(k-1)`` — and the request, and returns the command
``v(k)`` with its diagnostics. The caller (the env wrapper) owns ``v(k-1)``.

Algorithm 2 of the paper, per call:

1. the joint box (7), (8), (9)/(33); obstacle rows (5) and, when the stop test
   (16) fires, the joint braking (17);
2. ``q_b`` at the centre (20) or the maximal-deceleration point (21);
3. the task velocity from ``q_b`` (22) and the weighted IVK at ``q(k)`` —
   the two-task hierarchy (23) or the passive-avoidance iterations;
4. the scaling (24)-(26) from ``q_b`` and the command (19).

``scheme="algorithm1"`` is the paper's strawman instead: the intuitive position
form (6), no displaced configuration (``q_b = q``), scaling from ``q(k)``.

Everything broadcasts over leading batch dimensions: ``q``, ``v_prev`` (..., n).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from rcc_gym.control import kernels
from rcc_gym.control.bounds import PositionForm, UVariant, joint_box, max_deceleration_velocity
from rcc_gym.control.displaced import (
    DISPLACED_CHOICES,
    SELF_MOTION_DAMPING,
    DisplacedChoice,
    damped_centre_velocity,
    displaced_velocity,
)
from rcc_gym.control.ivk import Task, normalised_weights, prioritized_ivk
from rcc_gym.control.limits import FloatArray, JointLimits
from rcc_gym.control.obstacles import (
    Obstacles,
    StopTest,
    brake_bounds,
    braking_joints,
    obstacle_rows,
    paper_stop_distance,
    stop_travel_bound,
)
from rcc_gym.control.scaling import box_exceedance, displaced_command, exceedance, scale_factor
from rcc_gym.errors import InvalidConfigError, InvalidStateError

Scheme = Literal["displaced", "algorithm1"]
Law = Literal["hierarchy", "passive"]
Backend = Literal["compiled", "numpy"]

BOX_TOLERANCE = 1e-9
"""Slack [rad/s] (or [m/s] for obstacle rows) below which a bound counts as met.

Rounding in (33) and in ``q + v·dt`` costs a few ulps; a gap larger than this
between ``lower`` and ``upper`` is an empty box, and an obstacle row whose room
at ``q_b`` is below ``-BOX_TOLERANCE`` triggers the fallback.
"""


@dataclass(frozen=True, eq=False)
class Constraints:
    """Every constraint of one iteration, stacked (shapes (..., n) and (..., m))."""

    lower: FloatArray
    upper: FloatArray
    v_dec: FloatArray
    rows: FloatArray  # obstacle rows J_A, (..., m, n)
    row_limits: FloatArray  # d/dt, (..., m)
    triggered: np.ndarray  # stop test (16) fired, (..., m)
    braking: np.ndarray  # joints braking (17), (..., n)
    inside: np.ndarray  # pairs already inside their obstacle (d < 0), (..., m)


@dataclass(frozen=True, eq=False)
class FilterResult:
    r"""The command ``v(k)`` [rad/s] and how it was obtained.

    Attributes:
        command: ``v(k)``, shape (..., n).
        lower, upper: the admissible box after braking (17), (..., n).
        v_b0: ``(q_b - q)/dt`` [rad/s], (..., n); ``q_b = q + v_b0·dt``.
        v_b: the IVK solution from ``q_b`` before scaling, (..., n).
        p: the scaling factor (26), in [0, 1], shape (...,).
        braking: joints forced to brake by (17), (..., n).
        triggered: obstacle pairs whose stop test (16) fired, (..., m).
        passive_joints, passive_obstacles: rows avoided passively, (..., n), (..., m).
        active_joints: joints whose command sits on a bound of the box, (..., n).
        active_obstacles: obstacle rows met with equality, (..., m).
        fallback: the command was replaced by the maximal deceleration ``v_dec``
            because no scaling could satisfy every row (empty box, or an
            obstacle row already violated at ``q_b``), (...,).
        incompatible: the returned command still violates a row by more than
            :data:`BOX_TOLERANCE`, or a link is already inside an obstacle (only
            possible from a state set from outside, past the paper's heuristic
            stop test, or with ``scheme="algorithm1"``), (...,).
        iterations: passive-avoidance iterations used (1 for the hierarchy).
    """

    command: FloatArray
    lower: FloatArray
    upper: FloatArray
    v_b0: FloatArray
    v_b: FloatArray
    p: FloatArray
    braking: np.ndarray
    triggered: np.ndarray
    passive_joints: np.ndarray
    passive_obstacles: np.ndarray
    active_joints: np.ndarray
    active_obstacles: np.ndarray
    fallback: np.ndarray
    incompatible: np.ndarray
    iterations: int


def _flat(x: np.ndarray, batch: tuple[int, ...], tail: int, dtype: type = np.float64) -> np.ndarray:
    """``x`` broadcast to ``batch``, flattened to (size, *tail shape), C-contiguous and writeable.

    One compiled signature serves every caller; one state gives a view.
    """
    if not batch and x.ndim == tail:
        return np.require(x[None], dtype, ("C", "W"))
    shape = x.shape[x.ndim - tail :]
    return np.require(np.broadcast_to(x, batch + shape).reshape((math.prod(batch),) + shape), dtype, ("C", "W"))


class RccFilter:
    r"""Constraint-compliant filter of the paper (Algorithm 2), configured once.

    Args:
        limits: the joints' position, velocity and acceleration limits.
        dt: control period [s], ``0 < dt``.
        scheme: ``"displaced"`` (Algorithm 2, default) or ``"algorithm1"`` (the
            strawman: intuitive constraints, scaling from ``q(k)``).
        displaced: ``q_b`` at the ``"centre"`` (20), the ``"max_deceleration"``
            (21), or the ``"damped_centre"``: the centre moved against the
            arm's self-motion, so that a redundant arm whose end effector is
            told to stand still comes to rest (this package's; operational
            requests only, the centre for joint-velocity ones; see
            :func:`~rcc_gym.control.displaced.damped_centre_velocity`).
        law: ``"hierarchy"`` (23) or ``"passive"`` (passive avoidance, ``ex_max``).
        h: operational saturation (22) [m/s], ``h > 0``.
        damping: IVK damping ``λ`` [task unit], ``λ > 0`` (see :mod:`rcc_gym.control.ivk`).
        ex_max: exceedance above which a row is avoided passively, ``> 0``.
        variant: ``"U+"`` (default, ``max(U, 0)``) or ``"U"`` (as printed) in (33).
        position_form: ``"compatible"`` (9) or ``"intuitive"`` (6); defaults to
            the compatible form, and to the intuitive one for ``"algorithm1"``.
        envelope: environment envelope ``e`` of the stop test (16) [m], ``>= 0``.
        stop_test: ``"paper"`` (16) with ``d_stop`` (15), or ``"bound"`` (a
            provable travel bound, see :mod:`rcc_gym.control.obstacles`).
        backend: steps 3-4 (IVK from ``q_b``, passive avoidance, scaling) in
            one ``"compiled"`` call of :mod:`rcc_gym.control.kernels`
            (default), or in ``"numpy"``, the readable reference the compiled
            kernels are tested against.
    """

    def __init__(
        self,
        limits: JointLimits,
        dt: float,
        *,
        scheme: Scheme = "displaced",
        displaced: DisplacedChoice = "centre",
        law: Law = "hierarchy",
        h: float = 10.0,
        damping: float = 1e-3,
        ex_max: float = 1e3,
        variant: UVariant = "U+",
        position_form: PositionForm | None = None,
        envelope: float = 0.01,
        stop_test: StopTest = "paper",
        backend: Backend = "compiled",
    ) -> None:
        if not isinstance(limits, JointLimits):
            raise InvalidConfigError(f"limits must be a JointLimits, got {type(limits).__name__}")
        _check_choice("scheme", scheme, ("displaced", "algorithm1"))
        _check_choice("displaced", displaced, DISPLACED_CHOICES)
        _check_choice("law", law, ("hierarchy", "passive"))
        _check_choice("variant", variant, ("U+", "U"))
        _check_choice("stop_test", stop_test, ("paper", "bound"))
        _check_choice("backend", backend, ("compiled", "numpy"))
        if position_form is None:
            position_form = "intuitive" if scheme == "algorithm1" else "compatible"
        _check_choice("position_form", position_form, ("compatible", "intuitive"))
        self.dt = _check_positive("dt", dt)
        self.h = _check_positive("h", h)
        self.ex_max = _check_positive("ex_max", ex_max)
        self.damping = _check_positive("damping", damping)  # > 0: the solves must stay regular
        self.envelope = _check_positive("envelope", envelope, allow_zero=True)
        self.limits = limits
        self.scheme: Scheme = scheme
        self.displaced: DisplacedChoice = displaced
        self.law: Law = law
        self.variant: UVariant = variant
        self.position_form: PositionForm = position_form
        self.stop_test: StopTest = stop_test
        self.backend: Backend = backend
        # Speed [rad/s] a joint may shed per period moving up / down (damped_centre, compiled).
        self._brake_rooms = (-limits.a_min * self.dt, limits.a_max * self.dt)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.limits.n

    # -- step 1: the constraints -------------------------------------------------

    def constraints(self, q: FloatArray, v_prev: FloatArray, obstacles: Obstacles | None = None) -> Constraints:
        """Joint box (7)-(9), obstacle rows (5) and the braking (16)-(17) of one iteration."""
        lim, dt = self.limits, self.dt
        lower, upper = joint_box(q, v_prev, lim, dt, self.position_form, self.variant)
        v_dec = max_deceleration_velocity(v_prev, lim, dt)
        batch = q.shape[:-1]
        if obstacles is None or obstacles.count == 0:
            empty_rows = np.zeros(batch + (0, self.n))
            none = np.zeros(batch + (0,), dtype=bool)
            return Constraints(
                lower,
                upper,
                v_dec,
                empty_rows,
                np.zeros(batch + (0,)),
                none,
                np.zeros(batch + (self.n,), dtype=bool),
                none,
            )
        rows, row_limits = obstacle_rows(obstacles, dt)
        if self.scheme == "algorithm1":
            triggered = np.zeros(obstacles.distance.shape, dtype=bool)
            return Constraints(
                lower,
                upper,
                v_dec,
                rows,
                row_limits,
                triggered,
                np.zeros(batch + (self.n,), dtype=bool),
                obstacles.distance < 0.0,
            )
        if self.stop_test == "paper":
            d_stop = paper_stop_distance(obstacles, q, v_prev, lim, dt)
            moves_pair = np.abs(rows) > 1e-9
        else:
            if obstacles.reach is None:
                raise InvalidConfigError("stop_test='bound' needs Obstacles.reach")
            d_stop = stop_travel_bound(obstacles.reach, lower, upper, lim, dt)
            moves_pair = obstacles.reach > 0.0  # (m, n): braking_joints broadcasts it
        # (16); a pair already inside its obstacle does not brake: its row (5) keeps it from going
        # deeper, and braking would hold the arm in the obstacle (joints at rest stay at rest).
        triggered = (obstacles.distance - d_stop < self.envelope) & (obstacles.distance >= 0.0)
        braking = braking_joints(triggered, moves_pair)
        lower, upper = brake_bounds(lower, upper, braking, v_prev, v_dec, pin=self.stop_test == "bound")
        return Constraints(lower, upper, v_dec, rows, row_limits, triggered, braking, obstacles.distance < 0.0)

    # -- the two kinds of request ----------------------------------------------------

    def operational(
        self,
        q: FloatArray,
        v_prev: FloatArray,
        jacobian: FloatArray,
        target: FloatArray,
        forward: Callable[[FloatArray], FloatArray],
        obstacles: Obstacles | None = None,
        secondary: Task | None = None,
        null_velocity: FloatArray | None = None,
    ) -> FilterResult:
        r"""Filter an operational request: reach ``target`` (..., m) [m].

        Args:
            q, v_prev: joint positions [rad] and previous command [rad/s], (..., n).
            jacobian: task Jacobian at ``q(k)`` [m/rad], (..., m, n); it is not
                recomputed at ``q_b`` (III-D-3).
            target: desired task position ``X_des`` [m], (..., m).
            forward: ``q' -> X(q')``, forward kinematics of the task, (..., m).
            obstacles: obstacle pairs at ``q(k)``, or ``None``.
            secondary: an optional second-priority task ``(J₂, ẋ₂)`` (23), whose
                velocity ``ẋ₂`` is counted from ``q(k)``: from ``q_b`` the filter
                asks for ``ẋ₂ - J₂·v_b0``.
            null_velocity: a joint velocity ``z`` [rad/s] (..., n) asked in the
                null space of the tasks (below both), also counted from
                ``q(k)``: from ``q_b`` the filter projects ``z - v_b0``
                (:func:`~rcc_gym.control.ivk.null_space_velocity`).
        """
        self._check_state(q, v_prev)
        if null_velocity is not None and np.shape(null_velocity)[-1:] != (self.n,):
            raise InvalidStateError(f"null_velocity must have shape (..., {self.n}), got {np.shape(null_velocity)}")
        c = self.constraints(q, v_prev, obstacles)
        v_b0 = self._displaced_velocity(c, v_prev, jacobian)
        error = target - forward(q + v_b0 * self.dt)
        second = None
        if secondary is not None:
            j2, x2 = secondary
            second = (j2, x2 - (j2 @ v_b0[..., None])[..., 0])
        null = None if null_velocity is None else null_velocity - v_b0  # counted from q_b
        if self.backend == "compiled":  # (22) is computed in the kernel
            return self._compiled(c, v_b0, (jacobian, error), second, null=null)
        tasks: list[Task] = [(jacobian, saturated_velocity(error, self.h, self.dt))]  # (22)
        if second is not None:
            tasks.append(second)
        weights = normalised_weights(c.upper - c.lower)
        rooms = self._rooms(c, v_b0)
        if self.law == "passive" and self.scheme == "displaced":
            v_b, passive_j, passive_o, iterations, ex = self._passive_avoidance(tasks, weights, v_b0, c, rooms, null)
        else:
            v_b = prioritized_ivk(tasks, weights, self.damping, null)
            passive_j = np.zeros(v_b.shape, dtype=bool)
            passive_o = np.zeros(c.row_limits.shape, dtype=bool)
            iterations, ex = 1, None
        return self._finish(c, v_b0, v_b, passive_j, passive_o, iterations, ex, rooms)

    def joint_velocity(
        self, q: FloatArray, v_prev: FloatArray, v_des: FloatArray, obstacles: Obstacles | None = None
    ) -> FilterResult:
        r"""Filter a joint-velocity request ``v_des`` [rad/s], (..., n).

        The task is ``J = I`` with target ``q + v_des·dt``: ``v_b = v_des - v_b0``
        and ``v(k) = v_b0 + p·(v_des - v_b0)``, which is ``v_des`` itself
        whenever ``v_des`` satisfies every row.
        """
        self._check_state(q, v_prev)
        if v_des.shape != q.shape:
            raise InvalidStateError(f"v_des must have shape {q.shape}, got {v_des.shape}")
        c = self.constraints(q, v_prev, obstacles)
        v_b0 = self._displaced_velocity(c, v_prev)
        v_b = v_des - v_b0
        if self.backend == "compiled":
            result = self._compiled(c, v_b0, None, v_b=v_b)
        else:
            none_j = np.zeros(v_b.shape, dtype=bool)
            none_o = np.zeros(c.row_limits.shape, dtype=bool)
            result = self._finish(c, v_b0, v_b, none_j, none_o, 1)
        # Admissible requests come back bit for bit (v_b0 + (v_des - v_b0) may round).
        exact = (result.p == 1.0) & ~result.fallback
        np.copyto(result.command, v_des, where=exact[..., None])
        return result

    # -- steps 2 to 4 -------------------------------------------------------------------

    def _compiled(
        self,
        c: Constraints,
        v_b0: FloatArray,
        task: tuple[FloatArray, FloatArray] | None,
        second: Task | None = None,
        v_b: FloatArray | None = None,
        null: FloatArray | None = None,
    ) -> FilterResult:
        """Steps 3-4 in one call of :mod:`rcc_gym.control.kernels`.

        ``task`` is ``(J, e)``, the Jacobian and the task error from ``q_b``
        (the kernel applies (22)); ``second`` a second task; ``null`` a joint
        velocity for the null space of both (``null_velocity``); with
        ``task=None`` the given ``v_b`` is scaled (joint-velocity requests).
        """
        leading = [v_b0.shape[:-1], c.rows.shape[:-2]]  # the batch every input broadcasts to
        if task is not None:
            leading += [task[0].shape[:-2], task[1].shape[:-1]]
        if second is not None:
            leading += [second[0].shape[:-2], second[1].shape[:-1]]
        if null is not None:
            leading.append(null.shape[:-1])
        batch = np.broadcast_shapes(*leading)
        size = math.prod(batch)
        n, k = self.n, c.row_limits.shape[-1]

        def flat(x: np.ndarray, tail: int, dtype: type = np.float64) -> np.ndarray:
            return _flat(x, batch, tail, dtype)

        box = flat(c.lower, 1), flat(c.upper, 1), flat(v_b0, 1), flat(c.v_dec, 1)
        obstacle = flat(c.rows, 2), flat(c.row_limits, 1), flat(c.inside, 1, np.bool_)
        command, v_out = np.empty((size, n)), np.empty((size, n))
        p, fallback, incompatible = np.empty(size), np.empty(size, dtype=bool), np.empty(size, dtype=bool)
        passive_j, active_j = np.zeros((size, n), dtype=bool), np.empty((size, n), dtype=bool)
        passive_o, active_o = np.zeros((size, k), dtype=bool), np.empty((size, k), dtype=bool)
        displaced = self.scheme == "displaced"
        diagnostics = (command, p, active_j, active_o, fallback, incompatible)
        if task is None:
            v_out[:] = flat(v_b, 1)
            kernels.scale_batch(v_out, *box, *obstacle, displaced, BOX_TOLERANCE, *diagnostics)
            iterations = 1
        else:
            jac, error = task
            if second is None:
                j2, x2 = np.zeros((size, 0, n)), np.zeros((size, 0))
            else:
                j2, x2 = flat(second[0], 2), flat(second[1], 1)
            z = np.zeros((size, 0)) if null is None else flat(null, 1)
            iterations = kernels.operational_batch(
                flat(jac, 2), flat(error, 1), self.h, self.dt, j2, x2, z, *box, *obstacle,
                self.damping, self.ex_max, self.law == "passive" and displaced, displaced, BOX_TOLERANCE,
                command, v_out, p, passive_j, passive_o, active_j, active_o, fallback, incompatible,
            )  # fmt: skip

        def back(x: np.ndarray) -> np.ndarray:
            return x.reshape(batch + x.shape[1:]) if batch else x[0]

        return FilterResult(
            command=back(command),
            lower=c.lower,
            upper=c.upper,
            v_b0=v_b0,
            v_b=back(v_out),
            p=back(p),
            braking=c.braking,
            triggered=c.triggered,
            passive_joints=back(passive_j),
            passive_obstacles=back(passive_o),
            active_joints=back(active_j),
            active_obstacles=back(active_o),
            fallback=back(fallback),
            incompatible=back(incompatible),
            iterations=int(iterations),
        )

    def _displaced_velocity(self, c: Constraints, v_prev: FloatArray, jacobian: FloatArray | None = None) -> FloatArray:
        if self.scheme == "algorithm1":
            return np.zeros(c.lower.shape)
        if self.displaced == "damped_centre" and jacobian is not None:  # operational requests give both
            if self.backend == "numpy":
                return damped_centre_velocity(c.lower, c.upper, v_prev, jacobian, self.limits, self.dt, self.damping)
            batch = np.broadcast_shapes(c.lower.shape[:-1], v_prev.shape[:-1], jacobian.shape[:-2])
            out = np.empty((math.prod(batch), self.n))
            kernels.damped_centre_batch(
                _flat(c.lower, batch, 1), _flat(c.upper, batch, 1), _flat(v_prev, batch, 1),
                _flat(jacobian, batch, 2), *self._brake_rooms, self.damping**2, SELF_MOTION_DAMPING, out,
            )  # fmt: skip
            return out.reshape(batch + (self.n,))
        choice = "centre" if self.displaced == "damped_centre" else self.displaced  # joint space: no self-motion
        return displaced_velocity(c.lower, c.upper, c.v_dec, choice)

    @staticmethod
    def _rooms(c: Constraints, v_b0: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Every row's room from ``q_b`` (25): box up, box down, obstacle rows ``L_b``."""
        row_room = c.row_limits - (c.rows @ v_b0[..., None])[..., 0] if c.row_limits.shape[-1] else c.row_limits
        return c.upper - v_b0, c.lower - v_b0, row_room

    @staticmethod
    def _row_exceedances(
        v_b: FloatArray, rooms: tuple[FloatArray, FloatArray, FloatArray], rows: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        ex_box = box_exceedance(v_b, rooms[0], rooms[1])
        if not rows.shape[-2]:
            return ex_box, np.zeros(rooms[2].shape)
        return ex_box, exceedance((rows @ v_b[..., None])[..., 0], rooms[2])

    def _passive_avoidance(
        self,
        tasks: list[Task],
        weights: FloatArray,
        v_b0: FloatArray,
        c: Constraints,
        rooms_b: tuple[FloatArray, FloatArray, FloatArray],
        null: FloatArray | None = None,
    ) -> tuple[FloatArray, np.ndarray, np.ndarray, int, tuple[FloatArray, FloatArray]]:
        r"""Passive avoidance ([9] of the paper): freeze the rows that exceed ``ex_max``.

        A passive box row freezes its joint at ``q_b`` (weight 0, so exactly no
        share); passive obstacle rows form a top-priority level ``J_p·v_b = 0``.
        Each iteration adds the row of largest exceedance, until none exceeds
        ``ex_max`` or every row is passive. Returns the solution, the passive
        sets, the iteration count (the most any batch element needed) and the
        exceedances of the solution's rows. In a batch, each iteration solves
        only the elements whose passive set grew. ``null`` is a joint velocity
        for the null space of every level (``null_velocity`` from ``q_b``).
        """
        # First solve on the batch as it is: most calls end here, with no row above ex_max.
        v_first = prioritized_ivk(tasks, weights, self.damping, null)
        ex_first = self._row_exceedances(v_first, rooms_b, c.rows)
        if not (ex_first[0] > self.ex_max).any() and not (ex_first[1] > self.ex_max).any():
            none = np.zeros(v_first.shape, dtype=bool), np.zeros(c.row_limits.shape, dtype=bool)
            return v_first, none[0], none[1], 1, ex_first

        batch, n, m = v_b0.shape[:-1], self.n, c.row_limits.shape[-1]
        size = int(np.prod(batch, dtype=int))

        def flat(x: np.ndarray, tail: int) -> np.ndarray:
            return np.broadcast_to(x, batch + x.shape[x.ndim - tail :]).reshape((size,) + x.shape[x.ndim - tail :])

        rooms = tuple(flat(r, 1) for r in rooms_b)
        rows, w_all = flat(c.rows, 2), flat(weights, 1)
        flat_tasks = [(flat(jac, 2), flat(xdot, 1)) for jac, xdot in tasks]
        flat_null = None if null is None else flat(null, 1)
        v_b = flat(v_first, 1).copy()
        ex_box, ex_obs = flat(ex_first[0], 1).copy(), flat(ex_first[1], 1).copy()
        passive_j = np.zeros((size, n), dtype=bool)
        passive_o = np.zeros((size, m), dtype=bool)
        active = np.arange(size)
        iterations = 1
        while iterations <= n + m:
            ex = np.concatenate(
                [np.where(passive_j[active], 0.0, ex_box[active]), np.where(passive_o[active], 0.0, ex_obs[active])],
                axis=-1,
            )
            grow = ex.max(axis=-1) > self.ex_max
            if not grow.any():
                break
            active, worst = active[grow], ex[grow].argmax(axis=-1)
            joint, obstacle = worst < n, worst >= n
            passive_j[active[joint], worst[joint]] = True
            passive_o[active[obstacle], worst[obstacle] - n] = True
            iterations += 1
            level: list[Task] = []
            if passive_o[active].any():
                level.append((rows[active] * passive_o[active][..., None], np.zeros((active.size, m))))
            sub_tasks = [(jac[active], xdot[active]) for jac, xdot in flat_tasks]
            w = np.where(passive_j[active], 0.0, w_all[active])
            solved = prioritized_ivk(
                level + sub_tasks, w, self.damping, None if flat_null is None else flat_null[active]
            )
            v_b[active] = solved
            ex_box[active], ex_obs[active] = self._row_exceedances(
                solved, tuple(r[active] for r in rooms), rows[active]
            )

        def back(x: np.ndarray) -> np.ndarray:
            return x.reshape(batch + x.shape[1:])

        return back(v_b), back(passive_j), back(passive_o), iterations, (back(ex_box), back(ex_obs))

    def _finish(
        self,
        c: Constraints,
        v_b0: FloatArray,
        v_b: FloatArray,
        passive_j: np.ndarray,
        passive_o: np.ndarray,
        iterations: int,
        exceedances: tuple[FloatArray, FloatArray] | None = None,
        rooms: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    ) -> FilterResult:
        has_rows = bool(c.row_limits.shape[-1])
        rooms = self._rooms(c, v_b0) if rooms is None else rooms
        ex_box, ex_obs = exceedances if exceedances is not None else self._row_exceedances(v_b, rooms, c.rows)
        p = scale_factor(ex_box, ex_obs)  # (26)
        command = displaced_command(v_b0, p, v_b)  # (19)
        tol = BOX_TOLERANCE
        upper, lower = c.upper + tol, c.lower - tol
        if self.scheme == "displaced":
            fallback = (c.lower > upper).any(axis=-1)  # an empty box
            if has_rows:
                fallback |= (rooms[2] < -tol).any(axis=-1)  # an obstacle row already violated at q_b
            if fallback.any():
                command = np.where(fallback[..., None], c.v_dec, command)
        else:
            fallback = np.zeros(p.shape, dtype=bool)
        incompatible = ((command > upper) | (command < lower)).any(axis=-1)
        active_j = (command >= c.upper - tol) | (command <= c.lower + tol)
        if has_rows:
            row_velocity = (c.rows @ command[..., None])[..., 0]
            # a link already inside its obstacle breaks (5) whatever the command: reported as well
            incompatible |= (row_velocity > c.row_limits + tol).any(axis=-1) | c.inside.any(axis=-1)
            active_o = row_velocity >= c.row_limits - tol
        else:
            active_o = c.inside
        return FilterResult(
            command=command,
            lower=c.lower,
            upper=c.upper,
            v_b0=v_b0,
            v_b=v_b,
            p=p,
            braking=c.braking,
            triggered=c.triggered,
            passive_joints=passive_j,
            passive_obstacles=passive_o,
            active_joints=active_j,
            active_obstacles=active_o,
            fallback=fallback,
            incompatible=incompatible,
            iterations=iterations,
        )

    def _check_state(self, q: FloatArray, v_prev: FloatArray) -> None:
        if q.shape[-1:] != (self.n,) or v_prev.shape != q.shape:
            raise InvalidStateError(
                f"q and v_prev must have the same shape (..., {self.n}); got {q.shape} and {v_prev.shape}"
            )


def saturated_velocity(error: FloatArray, h: float, dt: float) -> FloatArray:
    r"""Task velocity (22) **[corrected]** [m/s]: ``ẋ = e/‖e‖·min(h, ‖e‖/dt)`` for a task error ``e`` [m], (..., m).

    The velocity that closes the error in one period, saturated at ``h``.
    """
    norm = np.linalg.norm(error, axis=-1, keepdims=True)
    speed = np.minimum(h, norm / dt)
    return np.divide(error * speed, norm, out=np.zeros_like(error), where=norm > 0.0)


def _check_choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise InvalidConfigError(f"{name} must be one of {allowed}, got {value!r}")


def _check_positive(name: str, value: float, allow_zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidConfigError(f"{name} must be a number, got {value!r}") from exc
    ok = np.isfinite(x) and (x >= 0.0 if allow_zero else x > 0.0)
    if not ok:
        rel = ">= 0" if allow_zero else "> 0"
        raise InvalidConfigError(f"{name} must be finite and {rel}, got {value!r}")
    return x

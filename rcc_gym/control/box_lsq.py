r"""Bounded least squares in the joint box: the task met as well as the rooms allow.

Not in the paper. Where the IVK solution ``v_b`` from ``q_b`` does not fit
the rooms (25), the paper's scaling (26) keeps its direction and shrinks it,
and saturation in the null space (:mod:`rcc_gym.control.sns`) keeps the task
direction and shrinks its magnitude once no redistribution fits. This module
gives up the direction instead: the increment is the one whose end-effector
velocity is closest to the task velocity among those in the rooms,

.. math::
    v_b = \arg\min_{\mathrm{down} \le v \le \mathrm{up}}
    \ \|J v - \dot x\|^2 + \nu\, v^\top W^{-1} v,
    \qquad \nu = \lambda^2 + \mu\,(1 - p),

``J`` (r, n) [m/rad] the rows of the task (and of the passive obstacle rows
above it, weighted by :data:`PASSIVE_ROW_WEIGHT`, target 0), ``ẋ`` (r,)
[m/s], ``W = diag(w)`` the normalised widths of the IVK, ``λ²`` its damping,
``p`` the paper's scale of the IVK solution on the box rows (the largest
``p ≤ 1`` with ``p·v_b`` in the rooms) and ``μ`` [m²/rad²] the filter's
``lsq_damping``. The end effector may leave the requested direction and
slide along a joint that sits on its bound (what a least-squares law, the QP
baseline or the local ceiling, does); the term ``μ(1 − p)`` keeps the
increment from ``q_b`` small when the request is far beyond the rooms, so
that joints which add little to the task (a wrist under a position task) do
not swing between their acceleration bounds to add it.

Where the IVK solution fits (``p = 1``), ``ν = λ²`` and the unconstrained
minimiser, ``W Jᵀ(J W Jᵀ + λ²I)⁻¹ ẋ``, is that solution: the filter does not
call this module and the command is the paper's. The objective is strictly
convex (``ν > 0``, every ``w_i > 0``; a joint of weight 0 has no room and
stays at 0), so the minimiser is unique and continuous in ``J``, ``ẋ``, the
rooms and ``p`` (itself continuous): the result does not depend on where the
search starts, no state is carried from one period to the next, and it
joins the paper's solution continuously as ``p → 1``.

The minimiser is found by a primal active-set method (bounded-variable least
squares): from a feasible point, the joints held at a bound are fixed there,
the free ones get the IVK solution of the residual task
``W_F J_Fᵀ(J_F W_F J_Fᵀ + νI)⁻¹(ẋ − J v_S)`` (one Cholesky solve of the
``r × r`` Gram system, as in :mod:`rcc_gym.control.ivk`), the step toward it
stops at the first bound it meets (that joint is fixed), and at the
minimiser of the free set the fixed joint whose gradient points into the box
the most is released. Every iterate lies in the rooms; the iterations end at
the KKT point, or after :data:`MAX_PASSES` ``· n`` passes with the last
(feasible) iterate. No allocation, except with passive obstacle rows.

What keeps the guarantees is not this module: the filter scales the result
by (26) over every row (box and obstacle rows) as for the paper's ``v_b``,
and since ``v_b = 0`` (the command ``q_b``) meets every row, the command
stays inside the same intersection whatever ``v_b`` this returns.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rcc_gym.control._jit import JIT
from rcc_gym.control.ivk import cho_solve, damped_gram_factor, prioritized

PASSIVE_ROW_WEIGHT = 1e2
"""Factor on a passive obstacle row (``J_p v_b = 0``) in the least squares: its residual costs 10⁴ times the task's."""

MAX_PASSES = 4
"""Active-set passes allowed per joint (the method ends in far fewer; the bound only caps rounding cycles)."""

_FREE, _UP, _DOWN, _HELD = 0, 1, 2, 3


@nb.njit(**JIT)
def _free_solution(
    jac: np.ndarray,
    xd: np.ndarray,
    w_free: np.ndarray,
    nu: float,
    x: np.ndarray,
    state: np.ndarray,
    out: np.ndarray,
    g: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""``out`` (n,): the fixed joints of ``x`` kept, the free ones ``W_F J_Fᵀ(J_F W_F J_Fᵀ + νI)⁻¹(ẋ − J_S x_S)``."""
    r, n = jac.shape
    chol = damped_gram_factor(jac, w_free, nu, g)
    y = g[:r, g.shape[1] - 1]  # the scratch's last column (the factor uses the others)
    for k in range(r):
        s = xd[k]
        for i in range(n):
            if state[i] != _FREE:
                s -= jac[k, i] * x[i]
        y[k] = s
    cho_solve(chol, y)
    for i in range(n):
        if state[i] != _FREE:
            out[i] = x[i]
            continue
        s = 0.0
        for k in range(r):
            s += jac[k, i] * y[k]
        out[i] = w_free[i] * s


@nb.njit(**JIT)
def box_least_squares(
    jac: np.ndarray,
    xd: np.ndarray,
    w: np.ndarray,
    nu: float,
    up: np.ndarray,
    down: np.ndarray,
    v: np.ndarray,
    g: np.ndarray,
    work: np.ndarray,
    state: np.ndarray,
) -> int:  # pragma: no cover - compiled
    r"""Minimise ``‖J v − ẋ‖² + ν Σ v_i²/w_i`` over ``down ≤ v ≤ up`` (see the module); returns the passes used.

    ``jac`` (r, n) [m/rad], ``xd`` (r,) [m/s], ``w`` (n,) the weights in [0, 1]
    (a joint of weight 0 stays at 0), ``nu`` ``ν > 0``, ``up``, ``down``
    (n,) the rooms (25) [rad/s] with ``down ≤ 0 ≤ up``. ``v`` (n,) holds a
    starting point on entry (any: it is clipped into the rooms) and the
    minimiser on exit. Scratch: ``g`` at least (r, r + 1), ``work`` (3, n),
    ``state`` (n,) int64 (on exit: 0 free, 1 at ``up``, 2 at ``down``, 3 held
    at 0 by its weight). Rooms that do not contain 0 (rounding: ``q_b``
    outside the box) give ``v = 0``; the filter's scaling then decides.
    """
    r, n = jac.shape
    w_free, target, grad = work[0], work[1], work[2]
    for i in range(n):
        if down[i] > up[i] or down[i] > 0.0 or up[i] < 0.0:
            v[:] = 0.0
            return 0
    for i in range(n):  # a feasible start: v clipped, the joints it clips fixed at that bound
        if w[i] <= 0.0:
            state[i], v[i], w_free[i] = _HELD, 0.0, 0.0
        elif v[i] >= up[i]:
            state[i], v[i], w_free[i] = _UP, up[i], 0.0
        elif v[i] <= down[i]:
            state[i], v[i], w_free[i] = _DOWN, down[i], 0.0
        else:
            state[i], w_free[i] = _FREE, w[i]
    passes = 0
    while passes < MAX_PASSES * n:
        passes += 1
        _free_solution(jac, xd, w_free, nu, v, state, target, g)
        alpha, blocking, blocking_up = 1.0, -1, False
        for i in range(n):  # the step toward the free set's minimiser, up to the first bound it meets
            if state[i] != _FREE:
                continue
            d = target[i] - v[i]
            if d > 0.0 and target[i] > up[i]:
                t = (up[i] - v[i]) / d
            elif d < 0.0 and target[i] < down[i]:
                t = (down[i] - v[i]) / d
            else:
                continue
            if t < alpha:
                alpha, blocking, blocking_up = t, i, d > 0.0
        for i in range(n):
            if state[i] == _FREE:
                v[i] += alpha * (target[i] - v[i])
        if blocking >= 0:  # fix the joint that met its bound, and solve the smaller problem
            state[blocking] = _UP if blocking_up else _DOWN
            v[blocking] = up[blocking] if blocking_up else down[blocking]
            w_free[blocking] = 0.0
            continue
        # the minimiser of the free set: release the fixed joint whose gradient points into the box the most
        scale = 0.0
        for i in range(n):
            grad[i] = 0.0
        for k in range(r):
            res = -xd[k]
            for i in range(n):
                res += jac[k, i] * v[i]
            scale = max(scale, abs(xd[k]))
            for i in range(n):
                grad[i] += jac[k, i] * res
        release, worst = -1, 1e-12 * (1.0 + scale)
        for i in range(n):
            if state[i] == _UP or state[i] == _DOWN:
                gi = grad[i] + nu * v[i] / w[i]
                pull = gi if state[i] == _UP else -gi  # > 0: moving off the bound lowers the objective
                if pull > worst:
                    release, worst = i, pull
        if release < 0:
            break
        state[release], w_free[release] = _FREE, w[release]
    return passes


@nb.njit(**JIT)
def box_scale_of(v: np.ndarray, up: np.ndarray, down: np.ndarray) -> float:  # pragma: no cover - compiled
    """Largest ``p ∈ [0, 1]`` with ``down ≤ p·v ≤ up`` (n,): the paper's scale (26) of ``v`` on the box rows alone."""
    p = 1.0
    for i in range(v.size):
        if v[i] > up[i]:
            p = min(p, max(up[i], 0.0) / v[i]) if v[i] > 0.0 else 0.0  # up < 0: no p fits (rounding)
        elif v[i] < down[i]:
            p = min(p, min(down[i], 0.0) / v[i]) if v[i] < 0.0 else 0.0
    return p


@nb.njit(**JIT)
def least_squares_in_box(
    a: np.ndarray,
    xd: np.ndarray,
    starts: np.ndarray,
    w: np.ndarray,
    lam2: float,
    mu: float,
    z: np.ndarray,
    up: np.ndarray,
    down: np.ndarray,
    v: np.ndarray,
    g: np.ndarray,
    work: np.ndarray,
    rhs: np.ndarray,
    state: np.ndarray,
) -> int:  # pragma: no cover - compiled
    r"""``redundancy="lsq"`` of one state: overwrite ``v`` (n,) with ``v_b`` (see the module); returns the passes.

    ``a``, ``xd``, ``starts`` (4 entries: the passive obstacle rows, the task,
    the second task), ``w``, ``lam2``, ``z``, ``g`` as
    :func:`~rcc_gym.control.ivk.prioritized`; ``mu`` ``μ ≥ 0`` [m²/rad²] (the
    filter's ``lsq_damping``); ``up``, ``down`` (n,) the rooms (25) [rad/s].
    ``v`` holds on entry the IVK solution (its box scale gives ``p``; it is
    also the start).

    The least squares runs on the passive obstacle rows (weighted by
    :data:`PASSIVE_ROW_WEIGHT`, target 0) and the task. A second task and
    ``z`` are then added as :func:`~rcc_gym.control.sns.saturate_in_null_space`
    adds them: solved in the null space of the rows above, with the weights
    of the joints the minimiser left free (the joints on a bound get none),
    and scaled on their own by the largest factor in [0, 1] that keeps every
    joint in its room, so they never take room from the task.

    Scratch: ``work`` (8, n), ``rhs`` (2·rows,), ``state`` (n,) int64.
    """
    n = w.size
    lo, task_end, rows = starts[1], starts[2], starts[3]
    if lo == 0:
        jac, target = a[:task_end], xd[:task_end]
    else:  # passive obstacle rows above the task: weighted rows of the same least squares (rare: allocate)
        jac, target = a[:task_end].copy(), xd[:task_end].copy()
        for k in range(lo):
            target[k] = 0.0
            for i in range(n):
                jac[k, i] *= PASSIVE_ROW_WEIGHT
    nu = lam2 + mu * (1.0 - box_scale_of(v, up, down))
    passes = box_least_squares(jac, target, w, nu, up, down, v, g, work[:3], state)
    if rows == task_end and z.size == 0:
        return passes
    best, w_best, lower_part = work[3], work[4], work[5]
    level = rhs[:rows]
    for i in range(n):
        best[i] = v[i]
        w_best[i] = w[i] if state[i] == _FREE else 0.0
    for k in range(rows):  # the levels above get nothing more; the second task what the minimiser left of it
        if k < task_end:
            level[k] = 0.0
        else:
            s = xd[k]
            for i in range(n):
                s -= a[k, i] * best[i]
            level[k] = s
    prioritized(a[:rows], level, starts, w_best, lam2, z, lower_part, g)
    t = 1.0
    for i in range(n):  # the largest t in [0, 1] with down <= best + t·lower_part <= up
        if lower_part[i] > 0.0:
            t = min(t, max(up[i] - best[i], 0.0) / lower_part[i])
        elif lower_part[i] < 0.0:
            t = min(t, min(down[i] - best[i], 0.0) / lower_part[i])
    for i in range(n):
        v[i] = best[i] + t * lower_part[i]
    return passes

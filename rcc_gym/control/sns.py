r"""Saturation in the null space: redundancy resolution that knows the joint box.

Not in the paper. The paper's scaling (26) shrinks the whole IVK solution
``v_b`` when one joint would leave its interval: a joint pinned at a range
limit that the task keeps pushing makes ``p`` fall toward 0, and the arm
stalls although the other joints could carry the task. This module resolves
the redundancy the way of *Saturation in the Null Space* (Flacco, De Luca,
Khatib, "Motion Control of Redundant Robots under Joint Constraints:
Saturation in the Null Space", ICRA 2012): a joint whose share would leave
its interval is fixed at the bound it would cross and removed from the
inverse kinematics, the task is solved again by the other joints, and the
task is scaled only when no redistribution fits.

It works on the increment from the displaced configuration ``q_b``: the
unknown is ``v_b`` of (19), with the rooms (25) ``down ≤ v_b ≤ up`` (``down
≤ 0 ≤ up``, since ``q_b`` lies in the box). With ``S`` the saturated joints,
``W_S`` the weights with those joints set to 0 and ``v_S`` the saturated
velocities (0 off ``S``), each pass solves the task levels of
:func:`~rcc_gym.control.ivk.prioritized` with the weights ``W_S``:

.. math::
    v_b(s) = s\,a + b,\qquad a = P_S(\dot x, z),\qquad b = v_S - P_S(J v_S, 0),

``P_S`` the prioritized weighted damped IVK (linear in its task velocities),
and takes the largest task scale ``s ∈ [0, 1]`` that keeps every joint in
its room. If ``s = 1`` fits, that is ``v_b``. Otherwise the most critical
joint (the one that limits ``s`` first) joins ``S`` at the bound it would
cross, and the next pass redistributes; when the free joints are fewer than
the rows of the task (and of the passive obstacle rows above it), the best
set seen is kept with its largest scale ``s*``. At most ``n`` passes, each
two small solves. The first pass is the paper's solution and its scale, so
``s*`` is never below the paper's ``p`` for the box rows.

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


@nb.njit(**JIT)
def task_scale_of(
    a: np.ndarray, b: np.ndarray, up: np.ndarray, down: np.ndarray, free: np.ndarray
) -> tuple[float, int]:  # pragma: no cover - compiled
    r"""Largest ``s ∈ [0, 1]`` with ``down ≤ s·a + b ≤ up`` on the free joints, and the most critical joint.

    ``a``, ``b``, ``up``, ``down`` (n,) [rad/s]; ``free`` (n,) bool. Returns
    ``(s, j)``: ``s = -1`` when no ``s ∈ [0, 1]`` fits (``b`` itself outside
    the room), ``j`` the free joint whose bound caps ``s`` first (``-1`` when
    no bound caps it below 1).
    """
    s_hi, s_lo, critical = 1.0, 0.0, -1
    for i in range(a.size):
        if not free[i]:
            continue
        if a[i] > 0.0:
            hi, lo = (up[i] - b[i]) / a[i], (down[i] - b[i]) / a[i]
        elif a[i] < 0.0:
            hi, lo = (down[i] - b[i]) / a[i], (up[i] - b[i]) / a[i]
        else:
            if b[i] > up[i] or b[i] < down[i]:
                return -1.0, i
            continue
        if hi < s_hi:
            s_hi, critical = hi, i
        s_lo = max(s_lo, lo)
    if s_lo > s_hi or s_hi < 0.0:
        return -1.0, critical
    return s_hi, critical


@nb.njit(**JIT)
def _split_into(
    a: np.ndarray,
    xd: np.ndarray,
    starts: np.ndarray,
    w_free: np.ndarray,
    lam2: float,
    z: np.ndarray,
    v_sat: np.ndarray,
    rhs: np.ndarray,
    g: np.ndarray,
    out_a: np.ndarray,
    out_b: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""``a = P_S(ẋ, z)`` and ``b = v_S - P_S(J v_S, 0)`` over the levels of ``starts`` (see the module).

    ``rhs`` (rows,) is scratch; ``g`` that of :func:`~rcc_gym.control.ivk.prioritized`.
    """
    n, rows = w_free.size, starts[starts.size - 1]
    lo, hi = starts[1], starts[2]
    if starts[0] == lo and hi == rows and z.size == 0:  # the task alone: one factor, two solves
        jac, y = a[lo:hi], rhs[: hi - lo]
        chol = damped_gram_factor(jac, w_free, lam2, g)
        for part in range(2):
            for r in range(hi - lo):
                if part == 0:
                    y[r] = xd[lo + r]
                else:
                    s_r = 0.0
                    for i in range(n):
                        s_r += jac[r, i] * v_sat[i]
                    y[r] = -s_r
            cho_solve(chol, y)
            out = out_a if part == 0 else out_b
            for i in range(n):
                s_i = 0.0
                for r in range(hi - lo):
                    s_i += jac[r, i] * y[r]
                out[i] = w_free[i] * s_i + (v_sat[i] if part == 1 else 0.0)
        return
    prioritized(a[:rows], xd[:rows], starts, w_free, lam2, z, out_a, g)
    for r in range(rows):
        s_r = 0.0
        for i in range(n):
            s_r += a[r, i] * v_sat[i]
        rhs[r] = -s_r
    prioritized(a[:rows], rhs[:rows], starts, w_free, lam2, z[:0], out_b, g)
    for i in range(n):
        out_b[i] += v_sat[i]


@nb.njit(**JIT)
def saturate_in_null_space(
    a: np.ndarray,
    xd: np.ndarray,
    starts: np.ndarray,
    w: np.ndarray,
    lam2: float,
    z: np.ndarray,
    up: np.ndarray,
    down: np.ndarray,
    range_up: np.ndarray,
    range_down: np.ndarray,
    v: np.ndarray,
    g: np.ndarray,
    work: np.ndarray,
    rhs: np.ndarray,
    free: np.ndarray,
) -> float:  # pragma: no cover - compiled
    r"""SNS of one state (see the module): overwrite ``v`` (n,) with ``v_b``, return the task scale ``s*``.

    ``a``, ``xd``, ``starts``, ``w``, ``lam2``, ``z``, ``g`` as
    :func:`~rcc_gym.control.ivk.prioritized` (the levels, the weights, the
    null-space velocity, the solves' scratch); ``starts`` has 4 entries: the
    passive obstacle rows, the task, the second task.
    ``up``, ``down`` (n,) the rooms (25) [rad/s]; ``range_up``, ``range_down``
    (n,) bool: whether that side of the joint's interval is a range bound
    (position (9)/(33), velocity (7) or the braking (17)) rather than its
    acceleration bound (8). Only a joint that would cross a range bound is
    saturated; when the most critical joint is held by its acceleration
    bound, the task is scaled (the paper's answer) with the joints
    saturated so far.

    The saturation runs on the levels down to the task. A second task and
    ``z`` are added afterwards with the weights of the chosen set, in the
    null space of the task, and scaled on their own by the largest factor in
    [0, 1] that keeps every joint in its room: they never take room from the
    task above them (strict priority, as in (23)). Without them, ``v`` holds
    on entry the first pass (``prioritized`` with the weights ``w``), which
    is not solved again.

    Scratch: ``work`` (8, n), ``rhs`` (2·rows,), ``free`` (n,) bool. ``s* = 0``
    with ``v = 0`` when even ``q_b`` sits outside the rooms (rounding); the
    filter's scaling then decides.
    """
    n = w.size
    needed = starts[2]  # the rows above and of the task
    sol_a, sol_b, v_sat, w_free, best = work[0], work[1], work[2], work[3], work[4]
    w_best, sat_best, lower_part = work[5], work[6], work[7]
    top = starts.copy()
    top[3] = top[2]  # the levels down to the task
    for i in range(n):
        free[i] = True
        v_sat[i] = 0.0
        w_free[i] = w[i]
        best[i] = 0.0
        w_best[i] = w[i]
        sat_best[i] = 0.0
    if starts[3] == starts[2] and z.size == 0:  # v holds the first pass already: the same problem
        for i in range(n):
            sol_a[i] = v[i]
            sol_b[i] = 0.0
    else:
        _split_into(a, xd, top, w_free, lam2, z[:0], v_sat, rhs, g, sol_a, sol_b)
    s_best = -1.0
    for _ in range(n):
        s, j = task_scale_of(sol_a, sol_b, up, down, free)
        if s > s_best:
            s_best = s
            for i in range(n):
                best[i] = s * sol_a[i] + sol_b[i]
                w_best[i] = w_free[i]
                sat_best[i] = v_sat[i]
        if s >= 1.0 or j < 0:
            break
        upward = sol_a[j] > 0.0 or (sol_a[j] == 0.0 and sol_b[j] > up[j])
        if not (range_up[j] if upward else range_down[j]):
            break  # held by its acceleration: scale, do not saturate
        free[j] = False  # saturate the critical joint at the bound it crosses
        v_sat[j] = up[j] if upward else down[j]
        w_free[j] = 0.0
        count = 0
        for i in range(n):
            count += w_free[i] > 0.0
        if count < needed:
            break
        _split_into(a, xd, top, w_free, lam2, z[:0], v_sat, rhs, g, sol_a, sol_b)
    s_best = max(s_best, 0.0)
    for i in range(n):
        v[i] = best[i]
    if starts[3] > starts[2] or z.size:  # the second task and z, below the task, with the room left
        rows = starts[3]
        scaled = rhs[rows : 2 * rows]
        for r in range(rows):  # the task at the scale it got, the levels around it as they are
            scaled[r] = s_best * xd[r] if starts[1] <= r < starts[2] else xd[r]
        _split_into(a, scaled, starts, w_best, lam2, z, sat_best, rhs[:rows], g, sol_a, sol_b)
        for i in range(n):
            free[i] = True
            lower_part[i] = sol_a[i] + sol_b[i] - best[i]
        t = task_scale_of(lower_part, best, up, down, free)[0]
        if t > 0.0:
            for i in range(n):
                v[i] = best[i] + t * lower_part[i]
    return s_best

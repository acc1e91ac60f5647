r"""Steps 3-4 of the filter compiled with numba: weighted IVK from ``q_b``, passive avoidance, scaling.

The readable NumPy implementation (:mod:`rcc_gym.control.ivk`,
:mod:`rcc_gym.control.scaling` and ``RccFilter(backend="numpy")``) is the
reference; this module computes the same thing in one compiled call per
filter step, a loop over the (flattened) batch, because for one arm the cost
of ~60 small NumPy calls is overhead, not arithmetic. The tests check both
backends against each other on random states (to rounding: the Gram systems
are solved here by Cholesky, there by LU).

Per batch element, with ``w`` the normalised widths of the box and the rooms
(25) from ``q_b``:

1. ``v_b`` by the prioritized weighted IVK (23) (the passive obstacle rows
   first, ``J_p·v_b = 0``; then the task; then the optional second task);
2. passive avoidance: while a row's exceedance is above ``ex_max``, make the
   worst row passive (a joint gets weight 0, an obstacle row joins the first
   level) and solve again;
3. the scaling (26) ``p = 1/max(1, max exceedance)``, the command (19)
   ``v = v_b0 + p·v_b``, the fallback to ``v_dec`` and the diagnostics.

No ``fastmath``: the exceedances use ``inf`` and exact comparisons.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


@nb.njit(**_JIT)
def _matvec(a: np.ndarray, x: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``a @ x`` for small matrices, without BLAS (numba's ``@`` needs SciPy's)."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        s = 0.0
        for j in range(a.shape[1]):
            s += a[i, j] * x[j]
        out[i] = s
    return out


@nb.njit(**_JIT)
def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``a @ b`` for small matrices, without BLAS."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for p in range(a.shape[1]):
            aip = a[i, p]
            for j in range(b.shape[1]):
                out[i, j] += aip * b[p, j]
    return out


@nb.njit(**_JIT)
def _cholesky(g: np.ndarray, lam2: float) -> None:  # pragma: no cover - compiled
    """Lower Cholesky factor of ``g = A + λ²I`` (k, k), ``A`` positive semi-definite, in place.

    Every pivot of such a matrix is at least ``λ²`` in exact arithmetic; a pivot
    that rounding pushed below is raised back to ``λ²``, so that a singular
    ``A`` with a tiny damping still gives a finite factor.
    """
    k = g.shape[0]
    for j in range(k):
        s = g[j, j]
        for p in range(j):
            s -= g[j, p] * g[j, p]
        d = np.sqrt(max(s, lam2))
        g[j, j] = d
        for i in range(j + 1, k):
            s = g[i, j]
            for p in range(j):
                s -= g[i, p] * g[j, p]
            g[i, j] = s / d


@nb.njit(**_JIT)
def _cho_solve(chol: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Solve ``L Lᵀ x = b`` with the factor of :func:`_cholesky` (a new ``x``)."""
    x = b.copy()
    _cho_solve_inplace(chol, x)
    return x


@nb.njit(**_JIT)
def _cho_solve_inplace(chol: np.ndarray, x: np.ndarray) -> None:  # pragma: no cover - compiled
    """Overwrite ``x`` (holding ``b``) with the solution of ``L Lᵀ x = b``."""
    k = x.size
    for i in range(k):
        s = x[i]
        for p in range(i):
            s -= chol[i, p] * x[p]
        x[i] = s / chol[i, i]
    for i in range(k - 1, -1, -1):
        s = x[i]
        for p in range(i + 1, k):
            s -= chol[p, i] * x[p]
        x[i] = s / chol[i, i]


@nb.njit(**_JIT)
def _damped_gram_factor(jac: np.ndarray, w: np.ndarray, lam2: float, g: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Cholesky factor of ``J W Jᵀ + λ² I`` (k, k), written into the scratch ``g`` (at least k × k)."""
    k, n = jac.shape
    g = g[:k, :k]
    for i in range(k):
        for j in range(i + 1):
            s = 0.0
            for p in range(n):
                s += jac[i, p] * w[p] * jac[j, p]
            g[i, j] = s
            g[j, i] = s
        g[i, i] += lam2
    _cholesky(g, lam2)
    return g


@nb.njit(**_JIT)
def _prioritized(
    a: np.ndarray,
    xd: np.ndarray,
    starts: np.ndarray,
    w: np.ndarray,
    lam2: float,
    z: np.ndarray,
    v: np.ndarray,
    g: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Prioritized weighted IVK over the levels ``a[starts[l]:starts[l+1]]`` (see ``ivk.prioritized_ivk``).

    Writes the solution into ``v`` (n,), plus, when ``z`` (n,) is not empty,
    ``z`` in the null space of every level (``ivk.null_space_velocity``); ``g``
    is scratch of at least (rows, rows + 1).
    """
    n = w.size
    v[:] = 0.0
    first, last = -1, -1
    for lev in range(starts.size - 1):
        if starts[lev + 1] > starts[lev]:
            last = lev
            if first < 0:
                first = lev
    proj = np.eye(n) if last > first else np.empty((0, 0))  # one level: no projector at all
    for lev in range(first, last + 1):
        lo, hi = starts[lev], starts[lev + 1]
        if hi == lo:
            continue
        jac = a[lo:hi]
        if lev == first:  # P = I and v = 0 so far
            jp = jac
            res = xd[lo:hi]
        else:
            jp = _matmul(jac, proj)
            res = xd[lo:hi] - _matvec(jac, v)
        chol = _damped_gram_factor(jp, w, lam2, g)
        if lev == last:  # the last level needs no projector: solve, don't invert
            y = g[: hi - lo, g.shape[1] - 1]  # the scratch's last column (the factor uses the others)
            y[:] = res
            _cho_solve_inplace(chol, y)
            for p in range(n):
                s = 0.0
                for i in range(hi - lo):
                    s += jp[i, p] * y[i]
                v[p] += w[p] * s
        else:  # rare (passive obstacle rows or a second task): allocations are fine here
            pinv = np.empty((n, hi - lo))  # W Jpᵀ G⁻¹, one column of Jp at a time
            for p in range(n):
                pinv[p, :] = _cho_solve(chol, jp[:, p] * w[p])
            v += _matvec(pinv, res)
            proj -= _matmul(pinv, jp)
    if z.size and last >= 0:  # W z - W Aᵀ (A W Aᵀ + λ²I)⁻¹ A W z, A every level's rows
        rows = a[starts[first] : starts[last + 1]]
        chol = _damped_gram_factor(rows, w, lam2, g)
        y = g[: rows.shape[0], g.shape[1] - 1]
        for i in range(rows.shape[0]):
            s = 0.0
            for p in range(n):
                s += rows[i, p] * w[p] * z[p]
            y[i] = s
        _cho_solve_inplace(chol, y)
        for p in range(n):
            s = 0.0
            for i in range(rows.shape[0]):
                s += rows[i, p] * y[i]
            v[p] += w[p] * (z[p] - s)


@nb.njit(**_JIT)
def _exceedances(
    v_b: np.ndarray, up: np.ndarray, down: np.ndarray, rows: np.ndarray, room: np.ndarray, ex: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Exceedances of the box rows (joints) then the obstacle rows into ``ex`` (n + k) (see ``scaling``)."""
    n = v_b.size
    for i in range(n):
        vi = v_b[i]
        r = up[i] if vi > 0.0 else down[i]
        if vi == 0.0:
            ex[i] = 0.0
        elif r * vi > 0.0:
            ex[i] = vi / r
        else:
            ex[i] = np.inf
    for g in range(rows.shape[0]):
        rv = 0.0
        for p in range(n):
            rv += rows[g, p] * v_b[p]
        if rv <= 0.0:
            ex[n + g] = 0.0
        elif room[g] > 0.0:
            ex[n + g] = rv / room[g]
        else:
            ex[n + g] = np.inf


@nb.njit(**_JIT)
def _finish(
    b: int,
    v_b: np.ndarray,
    ex: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    v_b0: np.ndarray,
    v_dec: np.ndarray,
    rows: np.ndarray,
    row_limits: np.ndarray,
    row_room: np.ndarray,
    inside: np.ndarray,
    displaced: bool,
    tol: float,
    command: np.ndarray,
    p_out: np.ndarray,
    active_j: np.ndarray,
    active_o: np.ndarray,
    fallback: np.ndarray,
    incompatible: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Scaling (26), command (19), fallback and diagnostics of batch element ``b``."""
    n, k = lower.shape[1], rows.shape[1]
    worst = 1.0
    for i in range(ex.size):
        if ex[i] > worst:
            worst = ex[i]
    p = 1.0 / worst
    p_out[b] = p
    fb = False
    if displaced:
        for i in range(n):
            fb |= lower[b, i] > upper[b, i] + tol  # an empty box
        for g in range(k):
            fb |= row_room[g] < -tol  # an obstacle row already violated at q_b
    fallback[b] = fb
    inc = False
    for i in range(n):
        c = v_dec[b, i] if fb else v_b0[b, i] + p * v_b[i]
        command[b, i] = c
        inc |= (c > upper[b, i] + tol) | (c < lower[b, i] - tol)
        active_j[b, i] = (c >= upper[b, i] - tol) | (c <= lower[b, i] + tol)
    for g in range(k):
        rv = 0.0
        for i in range(n):
            rv += rows[b, g, i] * command[b, i]
        inc |= (rv > row_limits[b, g] + tol) | inside[b, g]
        active_o[b, g] = rv >= row_limits[b, g] - tol
    incompatible[b] = inc


@nb.njit(**_JIT)
def _rooms(b, lower, upper, v_b0, rows, row_limits, up, down, room) -> None:  # pragma: no cover - compiled
    """Rooms (25) from ``q_b`` into ``up``, ``down`` (box) and ``room`` (obstacle rows)."""
    for i in range(lower.shape[1]):
        up[i] = upper[b, i] - v_b0[b, i]
        down[i] = lower[b, i] - v_b0[b, i]
    for g in range(rows.shape[1]):
        s = 0.0
        for i in range(lower.shape[1]):
            s += rows[b, g, i] * v_b0[b, i]
        room[g] = row_limits[b, g] - s


@nb.njit(**_JIT)
def operational_batch(
    jac: np.ndarray,
    error: np.ndarray,
    h: float,
    dt: float,
    jac2: np.ndarray,
    xdot2: np.ndarray,
    null: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    v_b0: np.ndarray,
    v_dec: np.ndarray,
    rows: np.ndarray,
    row_limits: np.ndarray,
    inside: np.ndarray,
    damping: float,
    ex_max: float,
    passive: bool,
    displaced: bool,
    tol: float,
    command: np.ndarray,
    v_b_out: np.ndarray,
    p_out: np.ndarray,
    passive_j: np.ndarray,
    passive_o: np.ndarray,
    active_j: np.ndarray,
    active_o: np.ndarray,
    fallback: np.ndarray,
    incompatible: np.ndarray,
) -> int:  # pragma: no cover - compiled
    """Steps 3-4 for a batch of operational requests; writes the outputs, returns the most iterations.

    Shapes: ``jac (B, m, n)``, ``error (B, m)`` (the task error from ``q_b``
    [m], turned into the velocity (22) ``e/‖e‖·min(h, ‖e‖/dt)``), ``jac2
    (B, m2, n)``, ``xdot2 (B, m2)`` (a second task, ``m2 = 0`` for none),
    ``null (B, n)`` (a joint velocity for the null space of the tasks, ``(B, 0)`` for none),
    box ``(B, n)``, ``rows (B, k, n)``, ``row_limits``/``inside (B, k)``.
    """
    big_b, m, n = jac.shape
    k, m2 = rows.shape[1], jac2.shape[1]
    lam2 = damping * damping
    a = np.empty((k + m + m2, n))
    xd = np.zeros(k + m + m2)
    starts = np.empty(4, dtype=np.int64)
    ex = np.empty(n + k)
    up, down, room, w, wp = np.empty(n), np.empty(n), np.empty(k), np.empty(n), np.empty(n)
    v_b = np.empty(n)
    gram = np.empty((k + m + m2, k + m + m2 + 1))  # scratch of the solves
    most = 1
    xdot = np.empty((big_b, m))
    for b in range(big_b):
        norm = 0.0
        for i in range(m):
            norm += error[b, i] * error[b, i]
        norm = np.sqrt(norm)  # (22)
        speed = min(h, norm / dt)
        for i in range(m):
            xdot[b, i] = error[b, i] * speed / norm if norm > 0.0 else 0.0
        top = 0.0  # weights: the box widths normalised by the largest
        for i in range(n):
            w[i] = max(upper[b, i] - lower[b, i], 0.0)
            top = max(top, w[i])
        for i in range(n):
            w[i] = w[i] / top if top > 0.0 else 0.0
        _rooms(b, lower, upper, v_b0, rows, row_limits, up, down, room)
        a[:m] = jac[b]
        xd[:m] = xdot[b]
        a[m : m + m2] = jac2[b]
        xd[m : m + m2] = xdot2[b]
        starts[0], starts[1], starts[2], starts[3] = 0, 0, m, m + m2
        _prioritized(a[: m + m2], xd[: m + m2], starts, w, lam2, null[b], v_b, gram)
        _exceedances(v_b, up, down, rows[b], room, ex)
        pj = passive_j[b]
        po = passive_o[b]
        pj[:] = False
        po[:] = False
        it = 1
        if passive:
            while it <= n + k:
                worst, best = 0, -1.0
                for i in range(n + k):
                    e = 0.0 if (pj[i] if i < n else po[i - n]) else ex[i]
                    if e > best:
                        worst, best = i, e
                if not best > ex_max:
                    break
                if worst < n:
                    pj[worst] = True
                else:
                    po[worst - n] = True
                it += 1
                kp = 0
                for g in range(k):
                    if po[g]:
                        a[kp] = rows[b, g]
                        xd[kp] = 0.0
                        kp += 1
                a[kp : kp + m] = jac[b]
                xd[kp : kp + m] = xdot[b]
                a[kp + m : kp + m + m2] = jac2[b]
                xd[kp + m : kp + m + m2] = xdot2[b]
                starts[0], starts[1], starts[2], starts[3] = 0, kp, kp + m, kp + m + m2
                for i in range(n):
                    wp[i] = 0.0 if pj[i] else w[i]
                _prioritized(a[: kp + m + m2], xd[: kp + m + m2], starts, wp, lam2, null[b], v_b, gram)
                _exceedances(v_b, up, down, rows[b], room, ex)
        most = max(most, it)
        v_b_out[b] = v_b
        _finish(
            b, v_b, ex, lower, upper, v_b0, v_dec, rows, row_limits, room, inside, displaced, tol,
            command, p_out, active_j, active_o, fallback, incompatible,
        )  # fmt: skip
    return most


@nb.njit(**_JIT)
def scale_batch(
    v_b: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    v_b0: np.ndarray,
    v_dec: np.ndarray,
    rows: np.ndarray,
    row_limits: np.ndarray,
    inside: np.ndarray,
    displaced: bool,
    tol: float,
    command: np.ndarray,
    p_out: np.ndarray,
    active_j: np.ndarray,
    active_o: np.ndarray,
    fallback: np.ndarray,
    incompatible: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Step 4 alone, for a given ``v_b (B, n)`` (joint-velocity requests)."""
    n, k = lower.shape[1], rows.shape[1]
    ex = np.empty(n + k)
    up, down, room = np.empty(n), np.empty(n), np.empty(k)
    for b in range(v_b.shape[0]):
        _rooms(b, lower, upper, v_b0, rows, row_limits, up, down, room)
        _exceedances(v_b[b], up, down, rows[b], room, ex)
        _finish(
            b, v_b[b], ex, lower, upper, v_b0, v_dec, rows, row_limits, room, inside, displaced, tol,
            command, p_out, active_j, active_o, fallback, incompatible,
        )  # fmt: skip


@nb.njit(**_JIT)
def damped_centre_batch(
    lower: np.ndarray,
    upper: np.ndarray,
    v_prev: np.ndarray,
    jac: np.ndarray,
    brake_pos: np.ndarray,
    brake_neg: np.ndarray,
    lam2: float,
    beta: float,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``v_b0`` of :func:`rcc_gym.control.displaced.damped_centre_velocity` per batch element, into ``out`` (B, n).

    ``brake_pos``/``brake_neg`` (n,): the speed [rad/s] a joint may shed in one
    period when it moves in the positive/negative direction (``-a_min·dt``, ``a_max·dt``).
    """
    size, n = lower.shape
    m = jac.shape[1]
    w, y, g = np.empty(n), np.empty(m), np.empty((m, m))
    for b in range(size):
        top = 0.0
        for i in range(n):
            w[i] = max(upper[b, i] - lower[b, i], 0.0)
            top = max(top, w[i])
        for i in range(n):
            w[i] = w[i] / top if top > 0.0 else 0.0
        chol = _damped_gram_factor(jac[b], w, lam2, g)
        for r in range(m):  # J v over the joints with room (a pinned joint, w = 0, is left out)
            s = 0.0
            for j in range(n):
                if w[j] > 0.0:
                    s += jac[b, r, j] * v_prev[b, j]
            y[r] = s
        _cho_solve_inplace(chol, y)
        ratio = np.inf
        for j in range(n):  # z = u - W Jᵀ (J W Jᵀ + λ²I)⁻¹ J u, u = v where w > 0 (else 0), kept in out[b]
            s = 0.0
            for r in range(m):
                s += jac[b, r, j] * y[r]
            z = (v_prev[b, j] if w[j] > 0.0 else 0.0) - w[j] * s
            out[b, j] = z
            if z != 0.0:
                ratio = min(ratio, (brake_pos[j] if z > 0.0 else brake_neg[j]) / abs(z))
        kappa = min(1.0, beta * ratio)
        for j in range(n):
            quarter = 0.25 * max(upper[b, j] - lower[b, j], 0.0)
            value = 0.5 * (lower[b, j] + upper[b, j]) - kappa * out[b, j]
            out[b, j] = min(max(value, lower[b, j] + quarter), upper[b, j] - quarter)

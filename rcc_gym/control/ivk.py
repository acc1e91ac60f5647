r"""Inverse velocity kinematics weighted by the joints' room to move (III-D-3).

Weighted, damped pseudo-inverse ([11] of the paper):

.. math::
    J^{\#}_W = W J^\top (J W J^\top + \lambda^2 I)^{-1},\qquad W = \mathrm{diag}(w),

with ``w`` the width of each joint's admissible interval, normalised by its
largest entry so that ``w ∈ [0, 1]``: a joint with no room (``w = 0``) gets no
share of the motion, exactly. ``λ`` [task unit] is a constant damping: the
solution differs from the exact weighted pseudo-inverse by a relative amount
of about ``λ²/σ²`` along a singular direction of singular value ``σ``; with
the default ``λ = 1e-3`` that is under 1e-4 for ``σ > 0.1 m/rad`` and keeps the
solve bounded at singularities. The Gram systems ``J W Jᵀ + λ²I`` are solved
by Cholesky.

Each piece is one compiled function of one state (:func:`prioritized`,
:func:`null_space_into`, :func:`weighted_pinv_into`, :func:`normalise`); the
public functions broadcast them over leading batch dimensions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np

from rcc_gym.control._jit import JIT, guvectorize, matmul, matvec
from rcc_gym.control.limits import FloatArray

Task = tuple[FloatArray, FloatArray]
"""A task ``(J, ẋ)``: Jacobian (..., m, n) and desired task velocity (..., m)."""


# -- one state, compiled -----------------------------------------------------------------------


@nb.njit(**JIT)
def normalise(w: np.ndarray) -> None:  # pragma: no cover - compiled
    """Widths ``w`` (n,) clamped at 0 and scaled by their largest entry into [0, 1], in place (all 0 stays 0)."""
    top = 0.0
    for i in range(w.size):
        w[i] = max(w[i], 0.0)
        top = max(top, w[i])
    for i in range(w.size):
        w[i] = w[i] / top if top > 0.0 else 0.0


@nb.njit(**JIT)
def cholesky(g: np.ndarray, lam2: float) -> None:  # pragma: no cover - compiled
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


@nb.njit(**JIT)
def cho_solve(chol: np.ndarray, x: np.ndarray) -> None:  # pragma: no cover - compiled
    """Overwrite ``x`` (holding ``b``) with the solution of ``L Lᵀ x = b`` (``L`` from :func:`cholesky`)."""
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


@nb.njit(**JIT)
def damped_gram_factor(jac: np.ndarray, w: np.ndarray, lam2: float, g: np.ndarray) -> np.ndarray:  # pragma: no cover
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
    cholesky(g, lam2)
    return g


@nb.njit(**JIT)
def weighted_pinv_into(
    jac: np.ndarray, w: np.ndarray, lam2: float, out: np.ndarray, g: np.ndarray
) -> None:  # pragma: no cover
    r"""``J^#_W = W Jᵀ (J W Jᵀ + λ²I)⁻¹`` (n, k) of ``J`` (k, n) into ``out``, one column of ``J`` at a time."""
    chol = damped_gram_factor(jac, w, lam2, g)
    for p in range(jac.shape[1]):
        column = jac[:, p] * w[p]
        cho_solve(chol, column)
        out[p, :] = column


@nb.njit(**JIT)
def null_space_into(
    rows: np.ndarray, w: np.ndarray, lam2: float, z: np.ndarray, v: np.ndarray, g: np.ndarray
) -> None:  # pragma: no cover - compiled
    r"""Add ``(I - J^#_W J)·W z = W z - W Aᵀ (A W Aᵀ + λ²I)⁻¹ A W z`` to ``v`` (n,); ``A = rows`` (k, n)."""
    n = w.size
    chol = damped_gram_factor(rows, w, lam2, g)
    y = g[: rows.shape[0], g.shape[1] - 1]  # the scratch's last column (the factor uses the others)
    for i in range(rows.shape[0]):
        s = 0.0
        for p in range(n):
            s += rows[i, p] * w[p] * z[p]
        y[i] = s
    cho_solve(chol, y)
    for p in range(n):
        s = 0.0
        for i in range(rows.shape[0]):
            s += rows[i, p] * y[i]
        v[p] += w[p] * (z[p] - s)


@nb.njit(**JIT)
def prioritized(
    a: np.ndarray,
    xd: np.ndarray,
    starts: np.ndarray,
    w: np.ndarray,
    lam2: float,
    z: np.ndarray,
    v: np.ndarray,
    g: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""Prioritized weighted IVK (23) **[corrected]** of one state, into ``v`` (n,).

    The levels are the rows ``a[starts[l]:starts[l+1]]`` (with their task
    velocities ``xd``), highest priority first; empty levels are skipped.
    Recursion ``v ← v + (J_l P)^#_W (ẋ_l - J_l v)``, ``P ← P - (J_l P)^#_W J_l P``
    from ``v = 0``, ``P = I``: for two tasks
    ``v = J₁^#ẋ₁ + (J₂P₁)^#(ẋ₂ - J₂J₁^#ẋ₁)``, ``P₁ = I - J₁^#J₁`` (the paper
    prints ``ẋ₂ - J₁^#ẋ₁``, which has the wrong size). When ``z`` (n,) is not
    empty, :func:`null_space_into` adds it in the null space of every level.
    ``g`` is scratch of at least (rows, rows + 1).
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
            jp = matmul(jac, proj)
            res = xd[lo:hi] - matvec(jac, v)
        if lev == last:  # the last level needs no projector: solve, don't invert
            chol = damped_gram_factor(jp, w, lam2, g)
            y = g[: hi - lo, g.shape[1] - 1]  # the scratch's last column (the factor uses the others)
            y[:] = res
            cho_solve(chol, y)
            for p in range(n):
                s = 0.0
                for i in range(hi - lo):
                    s += jp[i, p] * y[i]
                v[p] += w[p] * s
        else:  # rare (passive obstacle rows or a second task): allocations are fine here
            pinv = np.empty((n, hi - lo))
            weighted_pinv_into(jp, w, lam2, pinv, g)
            v += matvec(pinv, res)
            proj -= matmul(pinv, jp)
    if z.size and last >= 0:
        null_space_into(a[starts[first] : starts[last + 1]], w, lam2, z, v, g)


# -- broadcasting wrappers -----------------------------------------------------------------------


@guvectorize(["void(float64[:], float64[:])"], "(n)->(n)")
def _normalised(width, out):  # noqa: ANN001, ANN202  # pragma: no cover - compiled
    out[:] = width
    normalise(out)


@guvectorize(["void(float64[:, :], float64[:], float64, float64[:, :])"], "(m,n),(n),()->(n,m)")
def _weighted_pinv(jac, w, damping, out):  # noqa: ANN001, ANN202  # pragma: no cover - compiled
    weighted_pinv_into(jac, w, damping * damping, out, np.empty((jac.shape[0], jac.shape[0] + 1)))


@guvectorize(["void(float64[:, :], float64[:], float64, float64[:], float64[:])"], "(m,n),(n),(),(m)->(n)")
def _weighted_solve(jac, w, damping, xdot, out):  # noqa: ANN001, ANN202  # pragma: no cover - compiled
    m = jac.shape[0]
    prioritized(jac, xdot, np.array([0, m]), w, damping * damping, np.empty(0), out, np.empty((m, m + 1)))


@guvectorize(["void(float64[:, :], float64[:], float64, float64[:], float64[:])"], "(m,n),(n),(),(n)->(n)")
def _null_space(jac, w, damping, z, out):  # noqa: ANN001, ANN202  # pragma: no cover - compiled
    m = jac.shape[0]
    out[:] = 0.0
    null_space_into(jac, w, damping * damping, z, out, np.empty((m, m + 1)))


@nb.njit(**JIT)
def _prioritized_batch(a, xd, starts, w, lam2, z, out) -> None:  # noqa: ANN001  # pragma: no cover - compiled
    k = a.shape[1]
    g = np.empty((k, k + 1))
    for b in range(out.shape[0]):
        prioritized(a[b], xd[b], starts, w[b], lam2, z[b], out[b], g)


def normalised_weights(width: FloatArray) -> FloatArray:
    """Widths (..., n) clamped at 0 and scaled by their largest entry into [0, 1] (all zero stays zero)."""
    return _normalised(np.asarray(width, dtype=np.float64))


def weighted_pinv(jacobian: FloatArray, weights: FloatArray, damping: float) -> FloatArray:
    r"""``W Jᵀ (J W Jᵀ + λ² I)⁻¹``. Shapes: J (..., m, n), w (..., n) -> (..., n, m)."""
    return _weighted_pinv(jacobian, weights, damping)


def weighted_solve(jacobian: FloatArray, weights: FloatArray, damping: float, xdot: FloatArray) -> FloatArray:
    r"""``W Jᵀ (J W Jᵀ + λ² I)⁻¹ ẋ`` without forming the pseudo-inverse.

    Shapes: J (..., m, n), w (..., n), ẋ (..., m) -> (..., n).
    """
    return _weighted_solve(jacobian, weights, damping, xdot)


def null_space_velocity(jacobian: FloatArray, weights: FloatArray, damping: float, z: FloatArray) -> FloatArray:
    r"""``(I - J^#_W J)·W z``: the joint velocity ``z`` (..., n) [rad/s] moved into ``J``'s null space.

    The gradient projection of Liégeois, weighted like the IVK: a joint of
    weight 0 gets none of it, and ``J·result`` is 0 up to the damping
    (``λ²/σ²``, see the module). ``J`` (..., m, n) stacks every level above.
    A full-rank ``J₂ = I`` level in :func:`prioritized_ivk` would ask for the
    same motion, but its damped solve amplifies the damping's leak through
    ``P₁`` by ``1/λ²``; this form solves one well-posed ``m × m`` system.
    """
    return _null_space(jacobian, weights, damping, z)


def prioritized_ivk(
    tasks: Sequence[Task], weights: FloatArray, damping: float, null_velocity: FloatArray | None = None
) -> FloatArray:
    r"""Joint velocity (..., n) solving ``tasks`` in strict priority order (:func:`prioritized`).

    For two tasks this is the hierarchy (23) **[corrected]**:
    ``v = J₁^#ẋ₁ + (J₂P₁)^#(ẋ₂ - J₂J₁^#ẋ₁)``, ``P₁ = I - J₁^#J₁``.
    ``null_velocity`` ``z`` (..., n), if given, is added last in the null
    space of every task (:func:`null_space_velocity`).
    """
    weights = np.asarray(weights, dtype=np.float64)
    n = weights.shape[-1]
    shapes = [weights.shape[:-1]] + [np.shape(j)[:-2] for j, _ in tasks] + [np.shape(x)[:-1] for _, x in tasks]
    if null_velocity is not None:
        shapes.append(np.shape(null_velocity)[:-1])
    batch = np.broadcast_shapes(*shapes)
    size = int(np.prod(batch, dtype=np.int64))
    a = np.concatenate(
        [np.broadcast_to(j, batch + np.shape(j)[-2:]) for j, _ in tasks] or [np.empty(batch + (0, n))], -2
    )
    xd = np.concatenate(
        [np.broadcast_to(x, batch + np.shape(x)[-1:]) for _, x in tasks] or [np.empty(batch + (0,))], -1
    )
    starts = np.cumsum([0] + [np.shape(j)[-2] for j, _ in tasks], dtype=np.int64)
    z = np.empty((size, 0)) if null_velocity is None else np.broadcast_to(null_velocity, batch + (n,)).reshape(size, n)
    out = np.empty((size, n))
    _prioritized_batch(
        np.ascontiguousarray(a.reshape(size, -1, n), dtype=np.float64),
        np.ascontiguousarray(xd.reshape(size, -1), dtype=np.float64),
        starts,
        np.ascontiguousarray(np.broadcast_to(weights, batch + (n,)).reshape(size, n)),
        float(damping) * float(damping),
        np.ascontiguousarray(z, dtype=np.float64),
        out,
    )
    return out.reshape(batch + (n,))

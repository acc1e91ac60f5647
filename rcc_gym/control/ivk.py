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
solve bounded at singularities. All functions broadcast over leading batch
dimensions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rcc_gym.control.limits import FloatArray

Task = tuple[FloatArray, FloatArray]
"""A task ``(J, ẋ)``: Jacobian (..., m, n) and desired task velocity (..., m)."""


def normalised_weights(width: FloatArray) -> FloatArray:
    """Widths (..., n) scaled by their largest entry into [0, 1] (all zero stays zero)."""
    width = np.maximum(width, 0.0)
    top = np.max(width, axis=-1, keepdims=True)
    return np.divide(width, top, out=np.zeros_like(width), where=top > 0.0)


def weighted_pinv(jacobian: FloatArray, weights: FloatArray, damping: float) -> FloatArray:
    r"""``W Jᵀ (J W Jᵀ + λ² I)⁻¹``. Shapes: J (..., m, n), w (..., n) -> (..., n, m)."""
    jw = jacobian * weights[..., None, :]
    # (J W Jᵀ + λ²I) is symmetric, so solving for (J W) gives the transpose of the pseudo-inverse.
    return np.swapaxes(np.linalg.solve(_damped_gram(jw, jacobian, damping), jw), -1, -2)


def weighted_solve(jacobian: FloatArray, weights: FloatArray, damping: float, xdot: FloatArray) -> FloatArray:
    r"""``W Jᵀ (J W Jᵀ + λ² I)⁻¹ ẋ`` without forming the pseudo-inverse. Returns (..., n)."""
    jw = jacobian * weights[..., None, :]
    y = np.linalg.solve(_damped_gram(jw, jacobian, damping), xdot[..., None])
    return (np.swapaxes(jw, -1, -2) @ y)[..., 0]


def _damped_gram(jw: FloatArray, jacobian: FloatArray, damping: float) -> FloatArray:
    gram = jw @ np.swapaxes(jacobian, -1, -2)
    diagonal = np.einsum("...ii->...i", gram)  # a writable view of the diagonal
    diagonal += damping * damping
    return gram


def null_space_velocity(jacobian: FloatArray, weights: FloatArray, damping: float, z: FloatArray) -> FloatArray:
    r"""``(I - J^#_W J)·W z``: the joint velocity ``z`` (..., n) [rad/s] moved into ``J``'s null space.

    The gradient projection of Liégeois, weighted like the IVK: a joint of
    weight 0 gets none of it, and ``J·result`` is 0 up to the damping
    (``λ²/σ²``, see the module). ``J`` (..., m, n) stacks every level above.
    A full-rank ``J₂ = I`` level in :func:`prioritized_ivk` would ask for the
    same motion, but its damped solve amplifies the damping's leak through
    ``P₁`` by ``1/λ²``; this form solves one well-posed ``m × m`` system.
    """
    wz = weights * z
    return wz - weighted_solve(jacobian, weights, damping, (jacobian @ wz[..., None])[..., 0])


def prioritized_ivk(
    tasks: Sequence[Task], weights: FloatArray, damping: float, null_velocity: FloatArray | None = None
) -> FloatArray:
    r"""Joint velocity (..., n) solving ``tasks`` in strict priority order.

    Recursion ``v ← v + (J_i P)^#_W (ẋ_i - J_i v)``, ``P ← P - (J_i P)^#_W J_i P``,
    starting from ``v = 0``, ``P = I``. For two tasks this is the hierarchy
    (23) **[corrected]**: ``v = J₁^#ẋ₁ + (J₂P₁)^#(ẋ₂ - J₂J₁^#ẋ₁)``, ``P₁ = I - J₁^#J₁``
    (the paper prints ``ẋ₂ - J₁^#ẋ₁``, which has the wrong size).
    ``null_velocity`` ``z`` (..., n), if given, is added last in the null
    space of every task (:func:`null_space_velocity`).
    """
    v = _hierarchy(tasks, weights, damping)
    if null_velocity is None or not tasks:
        return v
    batch = np.broadcast_shapes(*(jac.shape[:-2] for jac, _ in tasks), weights.shape[:-1])
    stacked = np.concatenate([np.broadcast_to(jac, batch + jac.shape[-2:]) for jac, _ in tasks], axis=-2)
    return v + null_space_velocity(stacked, weights, damping, null_velocity)


def _hierarchy(tasks: Sequence[Task], weights: FloatArray, damping: float) -> FloatArray:
    v: FloatArray | None = None
    projector: FloatArray | None = None
    for k, (jac, xdot) in enumerate(tasks):
        jp = jac if projector is None else jac @ projector
        residual = xdot if v is None else xdot - (jac @ v[..., None])[..., 0]
        if k + 1 == len(tasks):  # the last level needs no projector: solve, don't invert
            step = weighted_solve(jp, weights, damping, residual)
        else:
            pinv = weighted_pinv(jp, weights, damping)
            step = (pinv @ residual[..., None])[..., 0]
            update = pinv @ jp
            projector = np.eye(weights.shape[-1]) - update if projector is None else projector - update
        v = step if v is None else v + step
    return np.zeros(weights.shape) if v is None else v

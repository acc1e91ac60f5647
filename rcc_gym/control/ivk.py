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


def prioritized_ivk(tasks: Sequence[Task], weights: FloatArray, damping: float) -> FloatArray:
    r"""Joint velocity (..., n) solving ``tasks`` in strict priority order.

    Recursion ``v ← v + (J_i P)^#_W (ẋ_i - J_i v)``, ``P ← P - (J_i P)^#_W J_i P``,
    starting from ``v = 0``, ``P = I``. For two tasks this is the hierarchy
    (23) **[corrected]**: ``v = J₁^#ẋ₁ + (J₂P₁)^#(ẋ₂ - J₂J₁^#ẋ₁)``, ``P₁ = I - J₁^#J₁``
    (the paper prints ``ẋ₂ - J₁^#ẋ₁``, which has the wrong size).
    """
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

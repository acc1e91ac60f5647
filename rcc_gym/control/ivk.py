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
    gram = jw @ np.swapaxes(jacobian, -1, -2)
    m = gram.shape[-1]
    gram = gram + (damping * damping) * np.eye(m)
    # (J W Jᵀ + λ²I) is symmetric, so solving for (J W)ᵀ gives the transpose we need.
    return np.swapaxes(np.linalg.solve(gram, jw), -1, -2)


def prioritized_ivk(tasks: Sequence[Task], weights: FloatArray, damping: float) -> FloatArray:
    r"""Joint velocity (..., n) solving ``tasks`` in strict priority order.

    Recursion ``v ← v + (J_i P)^#_W (ẋ_i - J_i v)``, ``P ← P - (J_i P)^#_W J_i P``,
    starting from ``v = 0``, ``P = I``. For two tasks this is the hierarchy
    (23) **[corrected]**: ``v = J₁^#ẋ₁ + (J₂P₁)^#(ẋ₂ - J₂J₁^#ẋ₁)``, ``P₁ = I - J₁^#J₁``
    (the paper prints ``ẋ₂ - J₁^#ẋ₁``, which has the wrong size).
    """
    n = weights.shape[-1]
    v = np.zeros(weights.shape)
    projector = np.broadcast_to(np.eye(n), weights.shape[:-1] + (n, n))
    for k, (jac, xdot) in enumerate(tasks):
        jp = jac @ projector if k else jac
        pinv = weighted_pinv(jp, weights, damping)
        residual = xdot - (jac @ v[..., None])[..., 0] if k else xdot
        v = v + (pinv @ residual[..., None])[..., 0]
        if k + 1 < len(tasks):
            projector = projector - pinv @ jp
    return v

r"""Choice of the displaced configuration ``q_b`` in the admissible box (III-C).

The filter works with the velocity ``v_b0 = (q_b - q)/dt`` [rad/s], so that
``q_b = q + v_b0·dt`` lies in ``E_C(k)`` exactly when ``lower <= v_b0 <= upper``.

Any point of the box gives a compliant command (19); the choice decides how
much room each joint keeps for the task, and what becomes of the motion the
task does not ask for. Besides the paper's centre (20) and maximal
deceleration (21), ``"damped_centre"`` (this package's) is the centre moved
against the arm's self-motion, so that a redundant arm told to hold its end
effector still comes to rest (see :func:`damped_centre_velocity`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from rcc_gym.control.ivk import normalised_weights, weighted_solve
from rcc_gym.control.limits import FloatArray, JointLimits
from rcc_gym.errors import InvalidConfigError

DisplacedChoice = Literal["centre", "max_deceleration", "damped_centre"]
DISPLACED_CHOICES: tuple[str, ...] = ("centre", "max_deceleration", "damped_centre")

SELF_MOTION_DAMPING = 0.5
"""Share of its deceleration room that a joint spends per period on the self-motion (``damped_centre``)."""


def displaced_velocity(lower: FloatArray, upper: FloatArray, v_dec: FloatArray, choice: DisplacedChoice) -> FloatArray:
    r"""``v_b0`` [rad/s] for the centre (20) or the maximal-deceleration point (21).

    Centre: ``v_b0 = (lower + upper)/2``. Maximal deceleration: ``v_b0 = v_dec``
    (12)-(13), clipped into ``[lower, upper]`` so that rounding (or a box
    tightened by other rows) never puts ``q_b`` outside ``E_C``. Shape (..., n).
    """
    if choice == "centre":
        return 0.5 * (lower + upper)
    if choice == "max_deceleration":
        return np.minimum(np.maximum(v_dec, lower), upper)
    raise InvalidConfigError(f"choice must be 'centre' or 'max_deceleration', got {choice!r} (damped_centre_velocity)")


def damped_centre_velocity(
    lower: FloatArray,
    upper: FloatArray,
    v_prev: FloatArray,
    jacobian: FloatArray,
    limits: JointLimits,
    dt: float,
    damping: float,
) -> FloatArray:
    r"""``v_b0`` [rad/s] at the centre (20) moved against the self-motion of ``v(k-1)``, (..., n).

    At the centre the box is ``v(k-1) ± a·dt`` away from position and velocity
    bounds, so ``v_b0 = v(k-1)``, and the IVK from ``q_b`` (weighted by the same
    ``W`` as here) adds task motion only: the self-motion of a redundant arm,
    ``z = (I - J^#_W J)·v(k-1)`` [rad/s] (joint motion that moves not the end
    effector), is kept as it is, step after step, even when the task asks the
    end effector to stand still. This choice takes

    .. math::
        v_{b0} = \mathrm{clip}\big(c - \kappa z,\; \mathrm{lower} + w/4,\;
        \mathrm{upper} - w/4\big),\quad
        \kappa = \min\big(1,\ \beta \min_i a_{\mathrm{dec},i}\,dt / |z_i|\big),

    with ``c`` the centre, ``w = upper - lower``, ``a_dec`` the deceleration
    limit on the side each ``z_i`` moves, and ``β`` = :data:`SELF_MOTION_DAMPING`:
    the self-motion loses a fraction ``κ`` per period (with equal limits,
    ``β·a·dt`` [rad/s] off its largest joint), and every joint keeps a quarter of its
    interval free on either side for the task. Where the arm has no
    self-motion (``z = 0``: at rest, or not redundant) this is the centre.
    ``z`` is the self-motion of the joints with room (``w > 0``), computed
    from ``v(k-1)`` with the other entries set to 0: a joint with no room
    (``w = 0``: pinned by the braking, or an empty interval; weight 0 in
    the IVK) has ``z_i = 0``, so it neither sets ``κ`` nor drags the free
    joints off their null space. The cut is at exactly 0: a joint with a
    sliver of room counts in full. An empty box
    (``lower > upper``) gives ``upper``; the filter then falls back to
    ``v_dec`` whatever ``v_b0`` is.
    Since ``J·z ≈ 0``, the move hardly changes ``X_b``, so the task is asked
    nearly the same motion.

    Args:
        lower, upper: the admissible box [rad/s], (..., n).
        v_prev: the previous command ``v(k-1)`` [rad/s], (..., n).
        jacobian: the task Jacobian at ``q(k)`` [m/rad], (..., m, n).
        limits: the joints' limits (``a_min``, ``a_max`` are used).
        dt: control period [s].
        damping: the IVK's damping ``λ`` (the same projector as the IVK's).
    """
    centre = 0.5 * (lower + upper)
    weights = normalised_weights(upper - lower)
    free = np.where(weights > 0.0, v_prev, 0.0)  # pinned joints (no room) move as the box says
    z = free - weighted_solve(jacobian, weights, damping, (jacobian @ free[..., None])[..., 0])
    room = np.where(z > 0.0, -limits.a_min, limits.a_max) * dt
    size = np.abs(z)
    ratio = np.divide(room, size, out=np.full_like(size, np.inf), where=size > 0.0)
    kappa = np.minimum(1.0, SELF_MOTION_DAMPING * np.min(ratio, axis=-1, keepdims=True))
    quarter = 0.25 * np.maximum(upper - lower, 0.0)
    return np.minimum(np.maximum(centre - kappa * z, lower + quarter), upper - quarter)

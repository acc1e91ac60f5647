r"""Choice of the displaced configuration ``q_b`` in the admissible box (III-C).

The filter works with the velocity ``v_b0 = (q_b - q)/dt`` [rad/s], so that
``q_b = q + v_b0·dt`` lies in ``E_C(k)`` exactly when ``lower <= v_b0 <= upper``.

Any point of the box gives a compliant command (19); the choice decides how
much room each joint keeps for the task, and what becomes of the motion the
task does not ask for. Besides the paper's centre (20) and maximal
deceleration (21), ``"damped_centre"`` (this package's) is the centre moved
against the arm's self-motion, so that a redundant arm told to hold its end
effector still comes to rest (see :func:`damped_centre_velocity`).

Each choice is one compiled function of one state; the public functions
broadcast it over leading batch dimensions.
"""

from __future__ import annotations

from typing import Literal

import numba as nb
import numpy as np

from rcc_gym.control._jit import JIT, guvectorize, vectorize
from rcc_gym.control.ivk import cho_solve, damped_gram_factor, normalise
from rcc_gym.control.limits import FloatArray, JointLimits
from rcc_gym.errors import InvalidConfigError

DisplacedChoice = Literal["centre", "max_deceleration", "damped_centre"]
DISPLACED_CHOICES: tuple[str, ...] = ("centre", "max_deceleration", "damped_centre")

SELF_MOTION_DAMPING = 0.5
"""Share of its deceleration room that a joint spends per period on the self-motion (``damped_centre``)."""


# -- one state, compiled ----------------------------------------------------------------------------


@nb.njit(**JIT)
def centre_of(lower: float, upper: float) -> float:  # pragma: no cover - compiled
    r"""Centre (20): ``v_b0 = (lower + upper)/2`` [rad/s]."""
    return 0.5 * (lower + upper)


@nb.njit(**JIT)
def max_deceleration_point(v_dec: float, lower: float, upper: float) -> float:  # pragma: no cover - compiled
    r"""Maximal deceleration (21): ``v_b0 = v_dec``, clipped into ``[lower, upper]`` [rad/s]."""
    return min(max(v_dec, lower), upper)


@nb.njit(**JIT)
def damped_centre_into(
    lower: np.ndarray,
    upper: np.ndarray,
    v_prev: np.ndarray,
    jac: np.ndarray,
    brake_pos: np.ndarray,
    brake_neg: np.ndarray,
    lam2: float,
    beta: float,
    w: np.ndarray,
    y: np.ndarray,
    g: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""``v_b0`` (n,) of :func:`damped_centre_velocity` for one state, into ``out``.

    ``brake_pos``/``brake_neg`` (n,): the speed [rad/s] a joint may shed in one
    period moving in the positive/negative direction (``-a_min·dt``, ``a_max·dt``);
    ``lam2 = λ²``, ``beta = β``; ``w`` (n,), ``y`` (m,) and ``g`` (m, m + 1) are scratch.
    """
    n, m = lower.size, jac.shape[0]
    for i in range(n):
        w[i] = upper[i] - lower[i]
    normalise(w)
    chol = damped_gram_factor(jac, w, lam2, g)
    for r in range(m):  # J v over the joints with room (a pinned joint, w = 0, is left out)
        s = 0.0
        for j in range(n):
            if w[j] > 0.0:
                s += jac[r, j] * v_prev[j]
        y[r] = s
    cho_solve(chol, y)
    ratio = np.inf
    for j in range(n):  # z = u - W Jᵀ (J W Jᵀ + λ²I)⁻¹ J u, u = v where w > 0 (else 0), kept in out
        s = 0.0
        for r in range(m):
            s += jac[r, j] * y[r]
        z = (v_prev[j] if w[j] > 0.0 else 0.0) - w[j] * s
        out[j] = z
        if z != 0.0:
            ratio = min(ratio, (brake_pos[j] if z > 0.0 else brake_neg[j]) / abs(z))
    kappa = min(1.0, beta * ratio)
    for j in range(n):
        quarter = 0.25 * max(upper[j] - lower[j], 0.0)
        value = centre_of(lower[j], upper[j]) - kappa * out[j]
        out[j] = min(max(value, lower[j] + quarter), upper[j] - quarter)


# -- broadcasting wrappers ---------------------------------------------------------------------------


@vectorize(["float64(float64, float64, float64, boolean)"])
def _displaced(lower, upper, v_dec, centre):  # noqa: ANN001, ANN202  # pragma: no cover - compiled
    return centre_of(lower, upper) if centre else max_deceleration_point(v_dec, lower, upper)


@guvectorize(
    ["void(float64[:], float64[:], float64[:], float64[:, :], float64[:], float64[:], float64, float64[:])"],
    "(n),(n),(n),(m,n),(n),(n),()->(n)",
)
def _damped_centre(lower, upper, v_prev, jac, brake_pos, brake_neg, lam2, out):  # noqa: ANN001, ANN202
    m = jac.shape[0]  # pragma: no cover - compiled
    damped_centre_into(
        lower, upper, v_prev, jac, brake_pos, brake_neg, lam2, SELF_MOTION_DAMPING,
        np.empty(lower.size), np.empty(m), np.empty((m, m + 1)), out,
    )  # fmt: skip


def displaced_velocity(lower: FloatArray, upper: FloatArray, v_dec: FloatArray, choice: DisplacedChoice) -> FloatArray:
    r"""``v_b0`` [rad/s] for the centre (20) or the maximal-deceleration point (21).

    Centre: ``v_b0 = (lower + upper)/2``. Maximal deceleration: ``v_b0 = v_dec``
    (12)-(13), clipped into ``[lower, upper]`` so that rounding (or a box
    tightened by other rows) never puts ``q_b`` outside ``E_C``. Shape (..., n).
    """
    if choice not in ("centre", "max_deceleration"):
        raise InvalidConfigError(
            f"choice must be 'centre' or 'max_deceleration', got {choice!r} (damped_centre_velocity)"
        )
    return _displaced(lower, upper, v_dec, choice == "centre")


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
    return _damped_centre(lower, upper, v_prev, jacobian, -limits.a_min * dt, limits.a_max * dt, float(damping) ** 2)

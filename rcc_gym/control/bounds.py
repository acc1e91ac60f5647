r"""Joint-level constraints as one admissible interval per joint on the command.

Every joint-level constraint of the paper is an interval on the next velocity
command ``v(k)`` [rad/s]. Each function below returns ``(lower, upper)`` of one
constraint family; :func:`joint_box` intersects them in one visible expression.
All functions broadcast over leading batch dimensions: ``q``, ``v_prev`` have
shape ``(..., n)`` and the returned bounds too.

The discrete model is (27): ``q(k+1) = q(k) + v(k)·dt``; the acceleration of
iteration k is ``(v(k) - v(k-1))/dt``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from rcc_gym.control.limits import FloatArray, JointLimits

PositionForm = Literal["compatible", "intuitive"]
UVariant = Literal["U+", "U"]


def velocity_bounds(limits: JointLimits) -> tuple[FloatArray, FloatArray]:
    r"""Velocity limits (7): ``v_min <= v <= v_max`` [rad/s]. Shape (n,)."""
    return limits.v_min, limits.v_max


def acceleration_bounds(v_prev: FloatArray, limits: JointLimits, dt: float) -> tuple[FloatArray, FloatArray]:
    r"""Acceleration limits (8): ``v(k-1) + a_min·dt <= v <= v(k-1) + a_max·dt`` [rad/s]."""
    return v_prev + limits.a_min * dt, v_prev + limits.a_max * dt


def position_bounds_intuitive(q: FloatArray, limits: JointLimits, dt: float) -> tuple[FloatArray, FloatArray]:
    r"""Position limits in the intuitive form (6): ``(q_min - q)/dt <= v <= (q_max - q)/dt``.

    Not compatible with (8): near a limit at speed the two intervals are
    disjoint (the paper's Fig. 4). Kept for the strawman Algorithm 1.
    """
    return (limits.q_min - q) / dt, (limits.q_max - q) / dt


def compatible_bound(distance: FloatArray, deceleration: FloatArray, dt: float, variant: UVariant = "U+") -> FloatArray:
    r"""Largest velocity [rad/s] from which a joint can still stop before a limit (33).

    With ``D >= 0`` the distance to the limit [rad] and ``A > 0`` the braking
    magnitude [rad/s²],

    .. math::
        s = \frac{\sqrt{2 A D}}{A\,dt} \quad (10),\qquad
        U(D, A) = \frac{D + \tfrac12 (s^2 - s) A\,dt^2}{(s + 1)\,dt} \quad (33).

    ``U`` is slightly negative when ``D < A·dt²/8`` (``s < 1/2``): a joint at
    rest in that thin layer would then have its maximal-deceleration velocity
    (0) outside the box. ``variant="U+"`` (default) returns ``max(U, 0)``,
    which closes that corner case; ``"U"`` is the printed formula.
    """
    d = np.maximum(distance, 0.0)
    s = np.sqrt(2.0 * deceleration * d) / (deceleration * dt)
    u = (d + 0.5 * (s * s - s) * deceleration * dt * dt) / ((s + 1.0) * dt)
    return np.maximum(u, 0.0) if variant == "U+" else u


def position_bounds_compatible(
    q: FloatArray, limits: JointLimits, dt: float, variant: UVariant = "U+"
) -> tuple[FloatArray, FloatArray]:
    r"""Position limits in the form compatible with the acceleration limits (9), (33).

    ``-U(q - q_min, a_max) <= v <= U(q_max - q, -a_min)``. The lower line is the
    mirror image of the upper one **[corrected]**: the paper prints it with
    ``<`` and ``q_min - q``, which its appendix's derivation does not give.
    """
    upper = compatible_bound(limits.q_max - q, -limits.a_min, dt, variant)
    lower = -compatible_bound(q - limits.q_min, limits.a_max, dt, variant)
    return lower, upper


def max_deceleration_velocity(v_prev: FloatArray, limits: JointLimits, dt: float) -> FloatArray:
    r"""Maximal-deceleration velocity (12)-(13) [rad/s], shape (..., n).

    ``v_dec = max(v(k-1) + a_min·dt, 0)`` if ``v(k-1) > 0``, else
    ``min(v(k-1) + a_max·dt, 0)``. The configuration ``q_decM = q + v_dec·dt``
    (11) lies in the compatible box (the paper's II-C claim, tested).
    """
    return np.where(
        v_prev > 0.0,
        np.maximum(v_prev + limits.a_min * dt, 0.0),
        np.minimum(v_prev + limits.a_max * dt, 0.0),
    )


def joint_box(
    q: FloatArray,
    v_prev: FloatArray,
    limits: JointLimits,
    dt: float,
    position_form: PositionForm = "compatible",
    variant: UVariant = "U+",
) -> tuple[FloatArray, FloatArray]:
    r"""Admissible interval ``[lower, upper]`` of every joint's next command [rad/s].

    .. math::
        lower = \max(v_{min},\ v(k-1) + a_{min}dt,\ \text{position lower})\\
        upper = \min(v_{max},\ v(k-1) + a_{max}dt,\ \text{position upper})

    with the position bound in the compatible form (9)/(33) (default) or the
    intuitive form (6). In configuration space the box is
    ``E_C(k) = [q + lower·dt, q + upper·dt]``. Shapes (..., n).
    """
    vel_lo, vel_hi = velocity_bounds(limits)
    acc_lo, acc_hi = acceleration_bounds(v_prev, limits, dt)
    if position_form == "compatible":
        pos_lo, pos_hi = position_bounds_compatible(q, limits, dt, variant)
    else:
        pos_lo, pos_hi = position_bounds_intuitive(q, limits, dt)
    lower = np.maximum(np.maximum(vel_lo, acc_lo), pos_lo)
    upper = np.minimum(np.minimum(vel_hi, acc_hi), pos_hi)
    return lower, upper

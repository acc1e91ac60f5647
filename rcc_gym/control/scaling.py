r"""Coherent scaling from the displaced configuration (24)-(26) and the command (19).

Every constraint is a row of ``J_C·v <= L`` (24). The joint box gives the
unit rows ``v_i <= upper_i`` and ``-v_i <= -lower_i``; obstacles give
``J_A·v <= d/dt`` (5). Shifted to ``q_b`` (25): ``L_b = L - J_C·v_b0``. The box
rows are handled without building ``J_C``: their products are ``±v_b``.
"""

from __future__ import annotations

import numpy as np

from rcc_gym.control.limits import FloatArray


def exceedance(row_velocity: FloatArray, row_room: FloatArray) -> FloatArray:
    r"""Exceedance ``(J_C v_b)_i / L_b,i`` of each row moving toward its bound.

    Rows that do not move toward their bound (``(J_C v_b)_i <= 0``) get 0; a
    row with no room (``L_b,i <= 0``) that is moved toward gets ``+inf``.
    """
    ratio = np.divide(row_velocity, row_room, out=np.full(row_velocity.shape, np.inf), where=row_room > 0.0)
    ratio[row_velocity <= 0.0] = 0.0
    return ratio


def box_exceedance(v_b: FloatArray, room_up: FloatArray, room_down: FloatArray) -> FloatArray:
    """Per-joint exceedance of the box rows ``±v <= ±bound`` (only the row moved toward counts). Shape (..., n).

    From ``q_b`` the room is ``room_up = upper - v_b0 >= 0`` moving up and
    ``room_down = lower - v_b0 <= 0`` moving down (25); the ratio with ``v_b``
    is positive when there is room and ``+inf`` when there is none (zero, or
    ``v_b0`` rounded past the bound).
    """
    room = np.where(v_b > 0.0, room_up, room_down)
    ratio = np.divide(v_b, room, out=np.full(v_b.shape, np.inf), where=room * v_b > 0.0)
    ratio[v_b == 0.0] = 0.0
    return ratio


def scale_factor(*row_exceedances: FloatArray) -> FloatArray:
    r"""Scaling factor (26) **[corrected]**: ``p = min(1, min_i L_b,i/(J_C v_b)_i)``.

    Computed as ``1/max(1, max_i exceedance_i)``, so ``p ∈ [0, 1]``. The printed
    (26) divides ``L_i``; it must be ``L_b,i`` (the rows shifted to ``q_b``).
    Shape (...,).
    """
    worst = np.ones(row_exceedances[0].shape[:-1])
    for ex in row_exceedances:
        if ex.shape[-1]:
            worst = np.maximum(worst, np.max(ex, axis=-1))
    return 1.0 / worst


def displaced_command(v_b0: FloatArray, p: FloatArray, v_b: FloatArray) -> FloatArray:
    r"""Command (19): ``v(k) = (q_b - q)/dt + p·v_b = v_b0 + p·v_b`` [rad/s]. Shape (..., n)."""
    return v_b0 + p[..., None] * v_b

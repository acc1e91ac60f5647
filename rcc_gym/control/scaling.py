r"""Coherent scaling from the displaced configuration (24)-(26) and the command (19).

Every constraint is a row of ``J_C·v <= L`` (24). The joint box gives the
unit rows ``v_i <= upper_i`` and ``-v_i <= -lower_i``; obstacles give
``J_A·v <= d/dt`` (5). Shifted to ``q_b`` (25): ``L_b = L - J_C·v_b0``. The box
rows are handled without building ``J_C``: their products are ``±v_b``.

Each equation is one compiled function of one state; the public functions
broadcast it over leading batch dimensions.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rcc_gym.control._jit import JIT, guvectorize, vectorize
from rcc_gym.control.limits import FloatArray

# -- one state, compiled ----------------------------------------------------------------------------


@nb.njit(**JIT)
def rooms_into(
    lower: np.ndarray,
    upper: np.ndarray,
    v_b0: np.ndarray,
    rows: np.ndarray,
    row_limits: np.ndarray,
    up: np.ndarray,
    down: np.ndarray,
    room: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r"""Rooms (25) from ``q_b``: ``up = upper - v_b0``, ``down = lower - v_b0`` (n,), ``room = L - J_A·v_b0`` (m,)."""
    n = lower.size
    for i in range(n):
        up[i] = upper[i] - v_b0[i]
        down[i] = lower[i] - v_b0[i]
    for g in range(rows.shape[0]):
        s = 0.0
        for i in range(n):
            s += rows[g, i] * v_b0[i]
        room[g] = row_limits[g] - s


@nb.njit(**JIT)
def box_exceedance_of(v_b: float, room_up: float, room_down: float) -> float:  # pragma: no cover - compiled
    """Exceedance of one joint's box rows (see :func:`box_exceedance`)."""
    room = room_up if v_b > 0.0 else room_down
    if v_b == 0.0:
        return 0.0
    if room * v_b > 0.0:
        return v_b / room
    return np.inf


@nb.njit(**JIT)
def exceedance_of(row_velocity: float, row_room: float) -> float:  # pragma: no cover - compiled
    """Exceedance of one row (see :func:`exceedance`)."""
    if row_velocity <= 0.0:
        return 0.0
    if row_room > 0.0:
        return row_velocity / row_room
    return np.inf


@nb.njit(**JIT)
def exceedances_into(
    v_b: np.ndarray, up: np.ndarray, down: np.ndarray, rows: np.ndarray, room: np.ndarray, ex: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Exceedances of the box rows (joints, ``ex[:n]``) then of the obstacle rows (``ex[n:]``) of one state."""
    n = v_b.size
    for i in range(n):
        ex[i] = box_exceedance_of(v_b[i], up[i], down[i])
    for g in range(rows.shape[0]):
        rv = 0.0
        for p in range(n):
            rv += rows[g, p] * v_b[p]
        ex[n + g] = exceedance_of(rv, room[g])


@nb.njit(**JIT)
def scale_factor_of(ex: np.ndarray) -> float:  # pragma: no cover - compiled
    r"""Scaling factor (26) **[corrected]** of one state from its rows' exceedances (see :func:`scale_factor`)."""
    worst = 1.0
    for i in range(ex.size):
        if ex[i] > worst:
            worst = ex[i]
    return 1.0 / worst


@nb.njit(**JIT)
def command_of(v_b0: float, p: float, v_b: float) -> float:  # pragma: no cover - compiled
    r"""Command (19) of one joint: ``v(k) = v_b0 + p·v_b`` [rad/s]."""
    return v_b0 + p * v_b


# -- broadcasting wrappers ---------------------------------------------------------------------------


@vectorize(["float64(float64, float64)"])
def _exceedance(row_velocity, row_room):  # noqa: ANN001, ANN202  # pragma: no cover - compiled
    return exceedance_of(row_velocity, row_room)


@vectorize(["float64(float64, float64, float64)"])
def _box_exceedance(v_b, room_up, room_down):  # noqa: ANN001, ANN202  # pragma: no cover - compiled
    return box_exceedance_of(v_b, room_up, room_down)


@guvectorize(["void(float64[:], float64[:])"], "(k)->()")
def _scale_factor(ex, out):  # noqa: ANN001, ANN202  # pragma: no cover - compiled
    out[0] = scale_factor_of(ex)


@vectorize(["float64(float64, float64, float64)"])
def _command(v_b0, p, v_b):  # noqa: ANN001, ANN202  # pragma: no cover - compiled
    return command_of(v_b0, p, v_b)


def exceedance(row_velocity: FloatArray, row_room: FloatArray) -> FloatArray:
    r"""Exceedance ``(J_C v_b)_i / L_b,i`` of each row moving toward its bound.

    Rows that do not move toward their bound (``(J_C v_b)_i <= 0``) get 0; a
    row with no room (``L_b,i <= 0``) that is moved toward gets ``+inf``.
    """
    return _exceedance(row_velocity, row_room)


def box_exceedance(v_b: FloatArray, room_up: FloatArray, room_down: FloatArray) -> FloatArray:
    """Per-joint exceedance of the box rows ``±v <= ±bound`` (only the row moved toward counts). Shape (..., n).

    From ``q_b`` the room is ``room_up = upper - v_b0 >= 0`` moving up and
    ``room_down = lower - v_b0 <= 0`` moving down (25); the ratio with ``v_b``
    is positive when there is room and ``+inf`` when there is none (zero, or
    ``v_b0`` rounded past the bound).
    """
    return _box_exceedance(v_b, room_up, room_down)


def scale_factor(*row_exceedances: FloatArray) -> FloatArray:
    r"""Scaling factor (26) **[corrected]**: ``p = min(1, min_i L_b,i/(J_C v_b)_i)``.

    Computed as ``1/max(1, max_i exceedance_i)`` over the rows of every
    argument (each (..., k)), so ``p ∈ [0, 1]``. The printed (26) divides
    ``L_i``; it must be ``L_b,i`` (the rows shifted to ``q_b``). Shape (...,).
    """
    batch = np.broadcast_shapes(*(np.shape(ex)[:-1] for ex in row_exceedances))
    stacked = [np.broadcast_to(ex, batch + np.shape(ex)[-1:]) for ex in row_exceedances]
    return _scale_factor(np.concatenate(stacked, axis=-1))


def displaced_command(v_b0: FloatArray, p: FloatArray, v_b: FloatArray) -> FloatArray:
    r"""Command (19): ``v(k) = (q_b - q)/dt + p·v_b = v_b0 + p·v_b`` [rad/s]. Shape (..., n)."""
    return _command(v_b0, np.asarray(p)[..., None], v_b)

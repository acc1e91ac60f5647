r"""Obstacle constraints (5) and their compatibility with the acceleration limits (15)-(17).

The caller (the kinematics layer) hands in, for every robot-segment/obstacle
pair ``g``, the signed distance ``d`` [m] from the segment's closest point A to
the obstacle's closest point B, the unit normal ``n`` from A to B, the
translational Jacobian ``J_p(A)`` [m/rad] and a callback that gives the
positions of the same material points A at another configuration. Shapes:
``distance (..., m)``, ``normal (..., m, 3)``, ``jacobian (..., m, 3, n)``,
``point (..., m, 3)``.

Two stop tests decide when a pair's joints must brake (17):

* ``"paper"`` — the paper's test (16), ``d - d_stop < e`` with the stop
  distance (15) ``d_stop = nᵀ(p_A(q_stop) - p_A(q))``. A cautious heuristic:
  ``d_stop`` is not an upper bound of the travel while braking.
* ``"bound"`` — ``d - δ⁺ < e`` with ``δ⁺`` an upper bound on how far any
  point of the pair's segment can travel during this step and a full brake
  that follows it (:func:`stop_travel_bound`). It makes the absence of
  collision provable; the argument is in ``docs/stop_bound.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from rcc_gym.control.limits import FloatArray, JointLimits

StopTest = Literal["paper", "bound"]


@dataclass(frozen=True, eq=False)
class Obstacles:
    r"""Robot-segment/obstacle pairs seen at the current configuration ``q(k)``.

    Attributes:
        distance: signed distance ``d`` between A and B [m]. Shape (..., m).
        normal: unit vector ``n`` from A to B. Shape (..., m, 3).
        jacobian: translational Jacobian of A, ``J_p(A)`` [m/rad]. Shape (..., m, 3, n).
        point: world position of A [m]. Shape (..., m, 3).
        positions_at: ``q' -> p_A(q')``, the positions of the same material
            points A at another configuration, shape (..., m, 3); used by the
            paper's stop distance (15).
        reach: ``reach[g, j]`` is an upper bound [m] on the distance from the
            axis of joint j to any point of pair g's segment, over all
            configurations, and 0 when joint j does not move that segment.
            Shape (m, n). Needed by the ``"bound"`` stop test.
    """

    distance: FloatArray
    normal: FloatArray
    jacobian: FloatArray
    point: FloatArray
    positions_at: Callable[[FloatArray], FloatArray] | None = None
    reach: FloatArray | None = None

    @property
    def count(self) -> int:
        """Number of pairs ``m``."""
        return int(self.distance.shape[-1])


def obstacle_rows(obstacles: Obstacles, dt: float) -> tuple[FloatArray, FloatArray]:
    r"""Rows of the obstacle constraint (5): ``J_A·v <= d/dt``.

    ``J_A = nᵀ·J_p(A)`` [m/rad], shape (..., m, n); the limit ``max(d, 0)/dt``
    [m/s], shape (..., m). A link already inside an obstacle (``d < 0``: only
    from a state set from outside, or past the paper's heuristic stop test) gets
    ``J_A·v <= 0``: it may not go deeper but may back out, where ``d/dt`` would
    ask it to leave within one period, which no admissible command can do.
    """
    rows = np.einsum("...mk,...mkn->...mn", obstacles.normal, obstacles.jacobian)
    return rows, np.maximum(obstacles.distance, 0.0) / dt


def braking_displacement(v: FloatArray, limits: JointLimits, dt: float) -> FloatArray:
    r"""Joint displacement [rad] while braking from velocity ``v`` to rest at full deceleration.

    In the discrete model (27) with the maximal-deceleration velocities
    (12)-(13) applied at every step: from ``v > 0`` with ``A = -a_min`` the
    velocities are ``v - jAdt`` for ``j = 1..N``, ``N = floor(v/(A·dt))``, then 0,
    so the displacement is ``dt·(N·v - A·dt·N(N+1)/2)``; mirrored for ``v < 0``.
    ``q_stop = q + braking_displacement(v_prev)``. Shape (..., n).
    """
    decel = np.where(v > 0.0, -limits.a_min, limits.a_max)
    speed = np.abs(v)
    steps = np.floor(speed / (decel * dt))
    travel = dt * (steps * speed - decel * dt * steps * (steps + 1.0) / 2.0)
    return np.sign(v) * np.maximum(travel, 0.0)


def paper_stop_distance(
    obstacles: Obstacles, q: FloatArray, v_prev: FloatArray, limits: JointLimits, dt: float
) -> FloatArray:
    r"""Stop distance (15): ``d_stop = nᵀ(p_A(q_stop) - p_A(q))`` [m], shape (..., m)."""
    if obstacles.positions_at is None:
        raise ValueError("the paper's stop test needs Obstacles.positions_at")
    q_stop = q + braking_displacement(v_prev, limits, dt)
    moved = obstacles.positions_at(q_stop) - obstacles.point
    return np.einsum("...mk,...mk->...m", obstacles.normal, moved)


def stop_travel_bound(
    reach: FloatArray, lower: FloatArray, upper: FloatArray, limits: JointLimits, dt: float
) -> FloatArray:
    r"""Upper bound ``δ⁺`` [m] on the travel of any point of each pair's segment.

    Covers one step at any command in the joint box ``[lower, upper]`` followed
    by a full brake (12)-(13) to rest. A point P moved by joints with angular
    speeds ``ω_j`` has speed at most ``Σ_j |ω_j|·r_j(P)``, ``r_j(P)`` its
    distance to axis j; integrating over a motion in which each joint moves
    monotonically gives ``δ⁺ = Σ_j reach_gj · θ_j`` with

    .. math::
        θ_j = \max_{v \in \{lower_j, upper_j\}} |v|\,dt + |\Delta q_{brake}(v)|.

    Shapes: ``reach (m, n)``, box ``(..., n)``, result ``(..., m)``.
    """
    ends = np.stack([upper, lower])  # both ends of the box in one pass
    travel = np.abs(ends) * dt + np.abs(braking_displacement(ends, limits, dt))
    theta = np.maximum(travel[0], travel[1])
    return np.einsum("mn,...n->...m", reach, theta)


def braking_joints(triggered: np.ndarray, moves_pair: np.ndarray) -> np.ndarray:
    r"""Joints that must brake (17): those that move a pair whose test (16) fired.

    ``triggered`` (..., m) bool, ``moves_pair`` (..., m, n) bool. Returns (..., n).
    """
    return (triggered[..., :, None] & moves_pair).any(axis=-2)


def brake_bounds(
    lower: FloatArray,
    upper: FloatArray,
    braking: np.ndarray,
    v_prev: FloatArray,
    v_dec: FloatArray,
    pin: bool = False,
) -> tuple[FloatArray, FloatArray]:
    r"""Tighten the joint box with the braking constraint (17).

    ``σ_i·v_i <= σ_i·v_dec,i`` with ``σ_i = sign(v_i(k-1))``; a joint at rest
    stays at rest. Since ``v_dec`` lies in the compatible box, the result is
    never empty. With ``pin=True`` (used by the ``"bound"`` stop test) a
    braking joint gets exactly ``v_dec``: its motion is then the monotone brake
    that the travel bound covers. Shapes (..., n).
    """
    if pin:
        return np.where(braking, v_dec, lower), np.where(braking, v_dec, upper)
    upper = np.where(braking & (v_prev >= 0.0), np.minimum(upper, v_dec), upper)
    lower = np.where(braking & (v_prev <= 0.0), np.maximum(lower, v_dec), lower)
    return lower, upper

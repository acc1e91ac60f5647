r"""Separation of a capsule (or sphere) from a box, compiled: the distance and closest points MuJoCo reports.

``mj_geomDistance`` costs about 1 µs per pair from Python, most of it the
call itself; a link against a wall is a capsule against a box, for which the
separation has a closed form. Written in the box's frame, the capsule's axis
is the segment ``P(t) = a + t·u``, ``t ∈ [0, 1]``, and its squared distance to
the box ``|x_i| ≤ h_i`` is

    f(t) = Σ_i max(0, |P_i(t)| − h_i)²,

convex and quadratic between the (at most six) values of ``t`` where a
coordinate crosses a face plane. Its minimum is the smallest of the
minima of those pieces, each in closed form; the distance is ``√f − r``. The
closest point of the box is the clamp of ``P(t*)`` to the box and that of
the capsule lies ``r`` from ``P(t*)`` toward it (``fromto`` as MuJoCo writes
it: capsule first).

This covers separated geoms only: when they overlap (``√f < r``, the axis
inside the box included) MuJoCo's penetration depth is the reference, and
:func:`capsule_box_into` returns ``NaN`` for the caller to ask MuJoCo.
"""

from __future__ import annotations

import mujoco
import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def capsule_box_into(
    centre: np.ndarray,
    rotation: np.ndarray,
    half_length: float,
    radius: float,
    box_centre: np.ndarray,
    box_rotation: np.ndarray,
    half_size: np.ndarray,
    fromto: np.ndarray,
    cuts: np.ndarray,
) -> float:  # pragma: no cover - compiled
    r"""Distance [m] from a capsule to a box that it does not overlap, closest points into ``fromto`` (6,).

    ``centre`` (3,) and ``rotation`` (9,) (row-major, MuJoCo's ``geom_xmat``)
    place the capsule, whose axis is its local ``z`` of half-length
    ``half_length`` (0 for a sphere) and whose radius is ``radius`` [m];
    ``box_centre``, ``box_rotation`` and ``half_size`` (3,) place the box.
    Returns ``NaN`` (``fromto`` untouched) when they overlap. ``cuts`` (8,) is scratch.
    """
    # The axis' end points in the box frame, Rᵀ(p ∓ L·z − c): P(t) = a + t·u.
    lo_end = (
        centre[0] - half_length * rotation[2] - box_centre[0],
        centre[1] - half_length * rotation[5] - box_centre[1],
        centre[2] - half_length * rotation[8] - box_centre[2],
    )
    hi_end = (
        centre[0] + half_length * rotation[2] - box_centre[0],
        centre[1] + half_length * rotation[5] - box_centre[1],
        centre[2] + half_length * rotation[8] - box_centre[2],
    )
    a = (
        _dot_column(box_rotation, 0, lo_end),
        _dot_column(box_rotation, 1, lo_end),
        _dot_column(box_rotation, 2, lo_end),
    )
    b = (
        _dot_column(box_rotation, 0, hi_end),
        _dot_column(box_rotation, 1, hi_end),
        _dot_column(box_rotation, 2, hi_end),
    )
    u = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    h = (half_size[0], half_size[1], half_size[2])
    # The pieces' ends, sorted: 0, 1 and the face crossings in between.
    cuts[0], cuts[1], count = 0.0, 1.0, 2
    for i in range(3):
        if u[i] != 0.0:
            for face in (h[i], -h[i]):
                t = (face - a[i]) / u[i]
                if 0.0 < t < 1.0:
                    k = count
                    while cuts[k - 1] > t:  # insertion: cuts[0] = 0 < t stops it
                        cuts[k] = cuts[k - 1]
                        k -= 1
                    cuts[k] = t
                    count += 1
    best_f, best_t = np.inf, 0.0
    for k in range(count - 1):
        lo, hi = cuts[k], cuts[k + 1]
        mid = 0.5 * (lo + hi)
        num = den = 0.0  # f on this piece: Σ over the coordinates outside of (a_i − s_i·h_i + t·u_i)²
        for i in range(3):
            x = a[i] + mid * u[i]
            if x > h[i]:
                num += (a[i] - h[i]) * u[i]
                den += u[i] * u[i]
            elif x < -h[i]:
                num += (a[i] + h[i]) * u[i]
                den += u[i] * u[i]
        t = lo if den == 0.0 else min(max(-num / den, lo), hi)
        f = 0.0
        for i in range(3):
            e = max(a[i] + t * u[i] - h[i], -h[i] - a[i] - t * u[i], 0.0)
            f += e * e
        if f < best_f:
            best_f, best_t = f, t
    gap = np.sqrt(best_f)
    if gap < radius or gap == 0.0:
        return np.nan
    # The axis point, its clamp to the box, both back in the world frame; the capsule's surface point.
    point = (a[0] + best_t * u[0], a[1] + best_t * u[1], a[2] + best_t * u[2])
    near = (min(max(point[0], -h[0]), h[0]), min(max(point[1], -h[1]), h[1]), min(max(point[2], -h[2]), h[2]))
    for c in range(3):
        p_w = box_centre[c]
        q_w = box_centre[c]
        for i in range(3):
            p_w += box_rotation[3 * c + i] * point[i]
            q_w += box_rotation[3 * c + i] * near[i]
        fromto[c] = p_w + (q_w - p_w) * (radius / gap)
        fromto[3 + c] = q_w
    return gap - radius


@nb.njit(cache=True, nogil=True, inline="always")
def _dot_column(rotation: np.ndarray, i: int, x: tuple[float, float, float]) -> float:  # pragma: no cover
    """``(Rᵀx)_i`` for a row-major rotation (9,)."""
    return rotation[i] * x[0] + rotation[3 + i] * x[1] + rotation[6 + i] * x[2]


def closed_form_shapes(model: mujoco.MjModel, pairs: np.ndarray) -> np.ndarray | None:
    """Per pair ``(half_length, radius, hx, hy, hz)`` (p, 5) [m], or ``None`` unless all are capsules on boxes.

    What :func:`separations_into` takes: every pair's link a capsule or a
    sphere, its obstacle a box. Otherwise ``None``: MuJoCo computes them.
    """
    link_types = model.geom_type[pairs[:, 0]]
    if not (np.isin(link_types, _CAPSULE_LIKE).all() and (model.geom_type[pairs[:, 1]] == _BOX).all()):
        return None
    shapes = np.zeros((len(pairs), 5))
    capsule = link_types == mujoco.mjtGeom.mjGEOM_CAPSULE
    shapes[:, 0] = np.where(capsule, model.geom_size[pairs[:, 0], 1], 0.0)
    shapes[:, 1] = model.geom_size[pairs[:, 0], 0]
    shapes[:, 2:] = model.geom_size[pairs[:, 1]]
    return shapes


_CAPSULE_LIKE = (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE))
_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)


@nb.njit(cache=True, nogil=True)
def separations_into(
    geom_xpos: np.ndarray,
    geom_xmat: np.ndarray,
    pairs: np.ndarray,
    shapes: np.ndarray,
    distance: np.ndarray,
    fromto: np.ndarray,
) -> bool:  # pragma: no cover - compiled
    """Every pair's distance (p,) [m] and ``fromto`` (p, 6) of one state, from ``mj_kinematics``' geom poses.

    ``pairs`` (p, 2): (link geom, box geom); ``shapes`` of :func:`closed_form_shapes`.
    Returns False, leaving the outputs partly written, as soon as a pair overlaps.
    """
    cuts = np.empty(8)
    for k in range(pairs.shape[0]):
        g, o = pairs[k, 0], pairs[k, 1]
        d = capsule_box_into(
            geom_xpos[g], geom_xmat[g], shapes[k, 0], shapes[k, 1], geom_xpos[o], geom_xmat[o], shapes[k, 2:],
            fromto[k], cuts,
        )  # fmt: skip
        if np.isnan(d):
            return False
        distance[k] = d
    return True

r"""A thin kinematics layer over MuJoCo: end effector, Jacobians, distances.

Everything the filter needs is computed by MuJoCo itself: forward kinematics
(``mj_kinematics``), the end-effector Jacobian (``mj_jacSite``), signed
distances and closest points between link capsules and obstacles
(``mj_geomDistance``) and their point Jacobians (``mj_jac``). Configurations
other than the env's (``q_b``, ``q_stop``) are evaluated on a separate
``MjData``, so the env's state is never disturbed.

The arm's joints must be hinges and be the first ``n`` entries of ``qpos``
(and of the velocities). A model may have other joints after them — a
gripper's, the scene's (``arm_joints``): they stay at the model's reference
configuration ``qpos0``.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numba as nb
import numpy as np

from rcc_gym.control import JointLimits, Obstacles
from rcc_gym.control.limits import FloatArray
from rcc_gym.errors import InvalidConfigError, InvalidLimitsError

DISTANCE_HORIZON = 10.0
"""Largest distance [m] that ``mj_geomDistance`` resolves; farther pairs read this value."""


class ArmKinematics:
    """Kinematics of one arm model.

    Args:
        model: the MuJoCo model; its ``njnt`` joints must all be hinges.
        ee_site: name of the end-effector site.
        task_axes: end-effector coordinates of the task (``(0, 1)`` for a planar arm).
        obstacle_geoms: names of static geoms to keep clear of.
        arm_joints: the arm is the model's first ``arm_joints`` joints; every
            joint by default. Any later joints are held at ``qpos0``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        ee_site: str,
        task_axes: Sequence[int] = (0, 1, 2),
        obstacle_geoms: Sequence[str] = (),
        arm_joints: int | None = None,
    ) -> None:
        self.model = model
        if arm_joints is None:
            self.n = int(model.njnt)
        elif isinstance(arm_joints, int | np.integer) and not isinstance(arm_joints, bool) and arm_joints >= 1:
            if arm_joints > model.njnt:
                raise InvalidConfigError(
                    f"arm_joints must be at most the model's {model.njnt} joints, got {arm_joints}"
                )
            self.n = int(arm_joints)
        else:
            raise InvalidConfigError(f"arm_joints must be an integer >= 1 or None, got {arm_joints!r}")
        if self.n == 0 or np.any(model.jnt_type[: self.n] != mujoco.mjtJoint.mjJNT_HINGE):
            raise InvalidConfigError("model must have at least one joint, and every arm joint must be a hinge")
        if not (
            np.array_equal(model.jnt_qposadr[: self.n], np.arange(self.n))
            and np.array_equal(model.jnt_dofadr[: self.n], np.arange(self.n))
        ):
            raise InvalidConfigError("the arm's joints must be the first n entries of qpos")
        self.site = _lookup(model, mujoco.mjtObj.mjOBJ_SITE, ee_site, "ee_site")
        self.task_axes = np.array(task_axes, dtype=int)
        if self.task_axes.ndim != 1 or not np.all(np.isin(self.task_axes, (0, 1, 2))) or not len(self.task_axes):
            raise InvalidConfigError(f"task_axes must be distinct indices among 0, 1, 2; got {task_axes!r}")
        self.obstacles = np.array(
            [_lookup(model, mujoco.mjtObj.mjOBJ_GEOM, g, "obstacle_geoms") for g in obstacle_geoms], dtype=int
        )
        self.links = self._collision_links()
        self.pairs = np.array([(g, o) for o in self.obstacles for g in self.links], dtype=int).reshape(-1, 2)
        self._pair_bodies = model.geom_bodyid[self.pairs[:, 0]].astype(int)
        self._scratch = mujoco.MjData(model)
        self._jacp = np.zeros((3, model.nv))
        self.reach = self._reach()

    # -- limits --------------------------------------------------------------------

    def position_limits(self) -> tuple[FloatArray, FloatArray]:
        """Joint ranges of the model [rad], shapes (n,); unlimited joints are an error."""
        if not np.all(self.model.jnt_limited[: self.n]):
            raise InvalidConfigError("every arm joint needs a range (position limits)")
        rng = np.array(self.model.jnt_range[: self.n], dtype=float)
        return rng[:, 0].copy(), rng[:, 1].copy()

    def joint_limits(self, velocity: object, acceleration: object) -> JointLimits:
        """:class:`JointLimits` from the model's ranges and velocity/acceleration limits (:func:`limit_pair` forms)."""
        q_min, q_max = self.position_limits()
        v_min, v_max = limit_pair("velocity_limits", velocity, self.n)
        a_min, a_max = limit_pair("acceleration_limits", acceleration, self.n)
        return JointLimits(q_min, q_max, v_min, v_max, a_min, a_max)

    # -- state ----------------------------------------------------------------------

    def update(self, data: mujoco.MjData, q: FloatArray, jacobians: bool = True) -> None:
        """Set the arm's joints to ``q`` [rad] and recompute positions (and what ``mj_jac`` needs)."""
        data.qpos[: self.n] = q
        mujoco.mj_kinematics(self.model, data)
        if jacobians:
            mujoco.mj_comPos(self.model, data)

    def ee_position(self, data: mujoco.MjData) -> FloatArray:
        """End-effector task coordinates [m], shape (m,)."""
        return data.site_xpos[self.site][self.task_axes]

    def ee_jacobian(self, data: mujoco.MjData) -> FloatArray:
        """Translational end-effector Jacobian of the task [m/rad], shape (m, n)."""
        mujoco.mj_jacSite(self.model, data, self._jacp, None, self.site)
        return self._jacp[self.task_axes, : self.n].copy()

    def forward(self, q: FloatArray) -> FloatArray:
        """End-effector task coordinates at another configuration ``q`` [m] (scratch data)."""
        self.update(self._scratch, q, jacobians=False)
        return self.ee_position(self._scratch).copy()

    # -- obstacles -----------------------------------------------------------------

    def distances(self, data: mujoco.MjData, fromto: FloatArray | None = None) -> FloatArray:
        """Signed distance [m] of every link/obstacle pair, shape (m,); closest points into ``fromto`` (m, 6)."""
        model = self.model
        if fromto is None:
            return np.array([mujoco.mj_geomDistance(model, data, g, o, DISTANCE_HORIZON, None) for g, o in self.pairs])
        return np.array(
            [
                mujoco.mj_geomDistance(model, data, g, o, DISTANCE_HORIZON, fromto[i])
                for i, (g, o) in enumerate(self.pairs)
            ]
        )

    def obstacle_pairs(self, data: mujoco.MjData, known: tuple[FloatArray, FloatArray] | None = None) -> Obstacles:
        """Distances, normals, closest points and point Jacobians of every pair, for (5), (15)-(17).

        ``known``: the ``(distances, fromto)`` of :meth:`distances` at this same
        state, when the caller has them (the env does after each step).
        """
        m, model = len(self.pairs), self.model
        if known is None:
            fromto = np.empty((m, 6))
            dist = self.distances(data, fromto)
        else:
            dist, fromto = known
        jac = np.empty((m, 3, self.n))
        for i in range(m):  # the Jacobian of each closest point A
            mujoco.mj_jac(model, data, jac[i], None, fromto[i, :3], self._pair_bodies[i])
        point = fromto[:, :3]
        normal = pair_normals(dist, fromto, data.geom_xpos[self.pairs[:, 1]])
        bodies = self._pair_bodies
        local = points_in_body_frames(point, data.xpos[bodies], data.xmat[bodies])

        def positions_at(q: FloatArray) -> FloatArray:
            self.update(self._scratch, q, jacobians=False)
            rot_q = self._scratch.xmat[bodies].reshape(-1, 3, 3)
            return self._scratch.xpos[bodies] + np.einsum("mij,mj->mi", rot_q, local)

        return Obstacles(dist, normal, jac, point, positions_at, self.reach)

    # -- model structure -------------------------------------------------------------

    def _collision_links(self) -> FloatArray:
        m = self.model
        moving = [
            g
            for g in range(m.ngeom)
            if self._joint_chain(m.geom_bodyid[g]) and (m.geom_contype[g] or m.geom_conaffinity[g])
        ]
        return np.array(moving, dtype=int)

    def _joint_chain(self, body: int) -> list[int]:
        """Arm joints that move ``body``, from the base outward (the held joints left out)."""
        chain: list[int] = []
        while body > 0:
            start, count = self.model.body_jntadr[body], self.model.body_jntnum[body]
            chain[:0] = [j for j in range(start, start + count) if j < self.n]
            body = self.model.body_parentid[body]
        return chain

    def _reach(self) -> FloatArray:
        r"""``reach[g, j]``: bound on the distance from joint j's axis to pair g's geom [m].

        The distance between consecutive joint anchors of a chain is fixed, and
        so is the distance from the last anchor to any point of the geom, which
        is at most ``|centre - anchor| + rbound``. Their sum from joint j bounds
        the distance from the anchor of j (so from its axis) to any point of the
        geom in every configuration (triangle inequality).
        """
        data = mujoco.MjData(self.model)
        self.update(data, np.zeros(self.n))
        reach = np.zeros((len(self.pairs), self.n))
        for i, (g, _) in enumerate(self.pairs):
            chain = self._joint_chain(self.model.geom_bodyid[g])
            anchors = data.xanchor[chain]
            tail = np.linalg.norm(data.geom_xpos[g] - anchors[-1]) + self.model.geom_rbound[g]
            hops = np.linalg.norm(np.diff(anchors, axis=0), axis=1)
            # distance bound from joint chain[k]: hops from k to the end, then the tail
            reach[i, chain] = np.concatenate([np.cumsum(hops[::-1])[::-1], [0.0]]) + tail
        return reach


LIMIT_FORMS = "a number s (±s), one array of n positive numbers (± each), or a pair (min, max) of numbers or arrays"


def limit_pair(name: str, value: object, n: int) -> tuple[object, object]:
    """``(min, max)`` of a velocity or acceleration limit given in one of :data:`LIMIT_FORMS`.

    A sequence of n numbers is the symmetric form (for a two-joint arm, two
    positive numbers; two others are a pair); any other sequence of two
    entries is a pair. Anything else is an :class:`~rcc_gym.errors.InvalidLimitsError`
    that names the accepted forms; the values themselves are checked by
    :class:`JointLimits`.
    """
    error = InvalidLimitsError(f"{name} must be {LIMIT_FORMS}, for n = {n} joints; got {value!r}")
    try:
        if not isinstance(value, tuple | list) and np.ndim(value) == 0:
            magnitude = abs(float(value))  # type: ignore[arg-type]
            return -magnitude, magnitude
        entries = list(value)  # type: ignore[call-overload]
        if len(entries) == n and all(np.ndim(e) == 0 for e in entries):
            symmetric = np.asarray(entries, dtype=np.float64)
            if len(entries) != 2 or np.all(symmetric > 0.0):
                return -symmetric, symmetric
        if len(entries) == 2:
            return entries[0], entries[1]  # (min, max): JointLimits checks them
    except (TypeError, ValueError) as exc:
        raise error from exc
    raise error


def pair_normals(distance: FloatArray, fromto: FloatArray, obstacle_centre: FloatArray) -> FloatArray:
    """Unit normals ``n`` from each pair's closest point A toward its obstacle, shape (..., m, 3).

    ``fromto`` (..., m, 6) is what ``mj_geomDistance`` writes: the closest points
    on the link, then on the obstacle. It runs from the link to the obstacle
    when they are apart and the other way when they overlap, so ``n`` flips
    with the sign of ``distance``; touching geoms (no gap) take the direction
    to the obstacle's centre.
    """
    distance = np.asarray(distance, dtype=np.float64)
    m = distance.shape[-1]
    rows = np.ascontiguousarray(distance.reshape(-1, m))
    out = np.empty((rows.shape[0], m, 3))
    fromto = np.ascontiguousarray(np.asarray(fromto, dtype=np.float64).reshape(-1, m, 6))
    _pair_normals_into(rows, fromto, np.ascontiguousarray(obstacle_centre, dtype=np.float64), out)
    return out.reshape(distance.shape + (3,))


@nb.njit(cache=True, nogil=True)
def _pair_normals_into(
    distance: np.ndarray, fromto: np.ndarray, obstacle_centre: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """:func:`pair_normals` of every row (N, p) into ``out`` (N, p, 3); ``obstacle_centre`` (p, 3)."""
    for b in range(distance.shape[0]):
        for k in range(distance.shape[1]):
            g0 = fromto[b, k, 3] - fromto[b, k, 0]
            g1 = fromto[b, k, 4] - fromto[b, k, 1]
            g2 = fromto[b, k, 5] - fromto[b, k, 2]
            norm = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            if norm <= 1e-12:  # touching: toward the obstacle's centre
                g0 = obstacle_centre[k, 0] - fromto[b, k, 0]
                g1 = obstacle_centre[k, 1] - fromto[b, k, 1]
                g2 = obstacle_centre[k, 2] - fromto[b, k, 2]
                norm = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            elif distance[b, k] < 0.0:  # overlapping: fromto runs from the obstacle to the link
                g0, g1, g2 = -g0, -g1, -g2
            norm = max(norm, 1e-12)
            out[b, k, 0], out[b, k, 1], out[b, k, 2] = g0 / norm, g1 / norm, g2 / norm


def points_in_body_frames(point: FloatArray, body_pos: FloatArray, body_xmat: FloatArray) -> FloatArray:
    """World points (..., m, 3) in the frames of their bodies (``xpos`` (..., m, 3), ``xmat`` (..., m, 9))."""
    rot = body_xmat.reshape(body_xmat.shape[:-1] + (3, 3))
    return np.einsum("...ji,...j->...i", rot, point - body_pos)


def _lookup(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, arg: str) -> int:
    idx = mujoco.mj_name2id(model, kind, name)
    if idx < 0:
        raise InvalidConfigError(f"{arg}: the model has no {kind.name[6:].lower()} named {name!r}")
    return int(idx)


class BatchKinematics:
    r"""The kinematics of ``N`` configurations of one arm, in ``(N, ...)`` buffers refreshed in place.

    One Python loop over the rows calls MuJoCo and writes straight into
    preallocated arrays: at ``q(k)``, ``mj_kinematics`` and ``mj_comPos``, the
    end-effector Jacobian (``mj_jacSite``) when asked for and, for every
    link/obstacle pair, ``mj_geomDistance`` and the Jacobian of the closest
    point (``mj_jac``); at other configurations (``q_b``, ``q_stop``),
    :meth:`forward` and :meth:`positions_at` on a scratch ``MjData``.

    The arm has no dynamics, so ``mj_kinematics`` is a function of ``qpos``
    alone and one ``MjData`` serves every row: each quantity is copied out as
    soon as it is computed. That keeps memory flat (an ``MjData`` reserves a
    13.6 MB arena) and the data in cache. After :meth:`refresh`, :attr:`data`
    holds the last refreshed row (for one row, the state itself).

    Args:
        kinematics: the arm's :class:`ArmKinematics`.
        num_rows: ``N >= 1``.
        jacobian: compute the end-effector Jacobian at every refresh.
        pair_geometry: compute the closest points' Jacobians, normals and
            body-frame points (what :meth:`obstacles` hands to the filter);
            without it only the distances are computed.

    Attributes:
        ee_position: end-effector task coordinates [m], (N, m).
        ee_jacobian: task Jacobian [m/rad], (N, m, n), when ``jacobian``.
        distance: signed link/obstacle distances [m], (N, p).
    """

    def __init__(
        self, kinematics: ArmKinematics, num_rows: int, *, jacobian: bool = True, pair_geometry: bool = True
    ) -> None:
        model = kinematics.model
        self.kinematics, self.model, self.num_rows = kinematics, model, int(num_rows)
        big_n, n, nv, p = self.num_rows, kinematics.n, model.nv, len(kinematics.pairs)
        self.n, self.p = n, p
        self.data = mujoco.MjData(model)
        self._scratch = mujoco.MjData(model)
        self._axes = kinematics.task_axes
        self._need_jac = bool(jacobian)
        self._need_pairs = bool(pair_geometry) and p > 0
        self._site_pos = np.zeros((big_n, 3))
        self._jac = np.zeros((big_n, 3, nv))
        self.distance = np.zeros((big_n, p))
        self._fromto = np.zeros((big_n, p, 6))
        self._pjac = np.zeros((big_n, p, 3, nv))
        self._xpos = np.zeros((big_n, model.nbody, 3))
        self._xmat = np.zeros((big_n, model.nbody, 9))
        self._normal = np.zeros((big_n, p, 3))
        self._local = np.zeros((big_n, p, 3))
        self._fk = np.zeros((big_n, 3))
        self._stop_xpos = np.zeros((big_n, model.nbody, 3))
        self._stop_xmat = np.zeros((big_n, model.nbody, 9))
        self._pair_geoms = [(int(g), int(o)) for g, o in kinematics.pairs]
        self._bodies = model.geom_bodyid[kinematics.pairs[:, 0]].astype(int) if p else np.zeros(0, dtype=int)
        self._views: list[list[tuple[int, int, int, np.ndarray, np.ndarray, np.ndarray]]] | None = None
        self._obstacle_centre = np.zeros((p, 3))
        self._local_stale = True
        self._first_row_obstacles: Obstacles | None = None
        if p:
            mujoco.mj_kinematics(model, self.data)
            self._obstacle_centre = self.data.geom_xpos[kinematics.pairs[:, 1]].copy()  # static geoms
        # The task rows of the site's position and Jacobian, refreshed in place.
        self.ee_position = np.zeros((big_n, len(self._axes)))
        self.ee_jacobian = np.zeros((big_n, len(self._axes), n))
        self._all = range(big_n)
        first = int(self._axes[0])
        consecutive = np.array_equal(self._axes, np.arange(first, first + len(self._axes)))
        self._axes_slice = slice(first, first + len(self._axes)) if consecutive else None

    def enable_pair_geometry(self) -> bool:
        """Compute the pairs' Jacobians and normals from the next refresh on; True if that is new."""
        if self._need_pairs or not self.p:
            return False
        self._need_pairs = True
        return True

    def refresh(self, q: FloatArray, rows: np.ndarray | range | None = None) -> None:
        """Kinematics at ``q`` (N, n) [rad] of the given rows (all by default) into the buffers."""
        rows = self._all if rows is None else rows
        model, data = self.model, self.data
        kinematics, com_pos, jac_site = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_jacSite
        geom_distance, jac = mujoco.mj_geomDistance, mujoco.mj_jac
        qpos, site_row, xpos, xmat = data.qpos[: self.n], data.site_xpos[self.kinematics.site], data.xpos, data.xmat
        site, site_pos, jacs, dist = self.kinematics.site, self._site_pos, self._jac, self.distance
        need_jac, need_pairs, pairs = self._need_jac, self._need_pairs, self._pair_geoms
        views = self._pair_views() if need_pairs else None
        for i in rows:
            qpos[:] = q[i]
            kinematics(model, data)
            if need_jac or need_pairs:
                com_pos(model, data)
            if need_jac:
                jac_site(model, data, jacs[i], None, site)
            site_pos[i] = site_row
            if views is not None:
                d_i = dist[i]
                for k, (g, o, body, fromto, point, pjac) in enumerate(views[i]):
                    d_i[k] = geom_distance(model, data, g, o, DISTANCE_HORIZON, fromto)
                    jac(model, data, pjac, None, point, body)
                self._xpos[i] = xpos
                self._xmat[i] = xmat
            elif pairs:
                for k, (g, o) in enumerate(pairs):
                    dist[i, k] = geom_distance(model, data, g, o, DISTANCE_HORIZON, None)
        axes = self._axes_slice  # a slice when the task axes are consecutive (a view, no index array)
        if axes is None:
            site_pos.take(self._axes, axis=1, out=self.ee_position)
            if need_jac:
                jacs[:, :, : self.n].take(self._axes, axis=1, out=self.ee_jacobian)
        else:
            self.ee_position[:] = site_pos[:, axes]
            if need_jac:
                self.ee_jacobian[:] = jacs[:, axes, : self.n]
        if need_pairs:
            _pair_normals_into(self.distance, self._fromto, self._obstacle_centre, self._normal)
            self._local_stale = True

    def forward(self, q: FloatArray) -> FloatArray:
        """End-effector task coordinates at other configurations ``q`` (N, n) [rad], (N, m) [m]."""
        model, scratch, kinematics = self.model, self._scratch, mujoco.mj_kinematics
        qpos, site_row, out = scratch.qpos[: self.n], scratch.site_xpos[self.kinematics.site], self._fk
        for i in range(len(q)):
            qpos[:] = q[i]
            kinematics(model, scratch)
            out[i] = site_row
        return out[: len(q), self._axes]

    def positions_at(self, q: FloatArray) -> FloatArray:
        """Positions [m] at configurations ``q`` (N, n) of the pairs' closest points A, shape (N, p, 3)."""
        model, scratch, kinematics = self.model, self._scratch, mujoco.mj_kinematics
        qpos, xpos, xmat = scratch.qpos[: self.n], scratch.xpos, scratch.xmat
        for i in range(len(q)):
            qpos[:] = q[i]
            kinematics(model, scratch)
            self._stop_xpos[i] = xpos
            self._stop_xmat[i] = xmat
        b, rows = self._bodies, len(q)
        if self._local_stale:  # the closest points A in their bodies' frames at q(k), computed when first needed
            self._local[:] = points_in_body_frames(self._fromto[:, :, :3], self._xpos[:, b], self._xmat[:, b])
            self._local_stale = False
        rot = self._stop_xmat[:rows][:, b].reshape(rows, self.p, 3, 3)
        return self._stop_xpos[:rows][:, b] + np.einsum("...ij,...j->...i", rot, self._local[:rows])

    def obstacles(self) -> Obstacles:
        """The pairs at the refreshed configurations, for the filter: views valid until the next refresh."""
        return Obstacles(
            self.distance,
            self._normal,
            self._pjac[..., : self.n],
            self._fromto[..., :3],
            self.positions_at,
            self.kinematics.reach,
        )

    def first_row_obstacles(self) -> Obstacles:
        """:meth:`obstacles` of row 0 alone, unbatched (shapes (p,), (p, 3), ...): views, built once."""
        if self._first_row_obstacles is None:
            self._first_row_obstacles = Obstacles(
                self.distance[0],
                self._normal[0],
                self._pjac[0, ..., : self.n],
                self._fromto[0, :, :3],
                self._first_row_positions_at,
                self.kinematics.reach,
            )
        return self._first_row_obstacles

    def forward_first_row(self, q: FloatArray) -> FloatArray:
        """:meth:`forward` of one configuration ``q`` (n,) [rad], (m,) [m]."""
        self._scratch.qpos[: self.n] = q
        mujoco.mj_kinematics(self.model, self._scratch)
        row = self._scratch.site_xpos[self.kinematics.site]
        return row[self._axes_slice].copy() if self._axes_slice is not None else row[self._axes]  # a copy

    def _first_row_positions_at(self, q: FloatArray) -> FloatArray:
        return self.positions_at(q[None])[0]

    def _pair_views(self) -> list[list[tuple[int, int, int, np.ndarray, np.ndarray, np.ndarray]]]:
        """Per row and pair: the geoms, the body, and the views MuJoCo writes ``fromto`` and ``J_p(A)`` into."""
        if self._views is None:
            self._views = [
                [
                    (g, o, int(body), self._fromto[i, k], self._fromto[i, k, :3], self._pjac[i, k])
                    for k, ((g, o), body) in enumerate(zip(self._pair_geoms, self._bodies, strict=True))
                ]
                for i in range(self.num_rows)
            ]
        return self._views

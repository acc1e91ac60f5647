r"""N arm-reaching envs stepped together: one MuJoCo loop, one call of the filter.

:class:`ArmReachVectorEnv` is the batched twin of ``gym.make_vec(id, N,
vectorization_mode="sync")`` over :class:`~rcc_gym.envs.reach.ArmReachEnv`
(inside its safety filter and ``TimeLimit``): the same seeds and actions give
the same observations, rewards, terminations, truncations and infos, up to the
last bits of float64 rounding (batched ``matmul``/``norm`` may sum in another
order). What differs is how a step is computed:

* the state of the N envs lives in ``(N, ...)`` arrays (``q``, ``v``, target,
  cost totals, elapsed steps);
* MuJoCo runs in one tight Python loop over the envs that writes straight into
  preallocated ``(N, ...)`` arrays: ``mj_kinematics``, ``mj_comPos``,
  ``mj_jacSite`` at ``q(k)``; for the wall, ``mj_geomDistance`` and ``mj_jac``
  per link/obstacle pair; forward kinematics at ``q_b`` (and ``q_stop``) when
  the filter asks for it;
* the filter (:class:`~rcc_gym.control.RccFilter`) runs once for all N envs on
  ``(N, n)`` arrays; it is stateless and broadcasts over the batch.

The kinematics at ``q(k)`` are computed once, right after ``q(k)`` is set,
and serve both the cost accounting of the step that reached ``q(k)`` and the
filter of the next one (the single env calls ``mj_geomDistance`` twice).

Departure from "one ``MjData`` per env": the env's state is ``(q, v)`` only
(there are no dynamics), and every quantity the step needs is copied out of
``MjData`` as soon as it is computed, so one ``MjData`` (plus one scratch for
``q_b``/``q_stop``) serves all N envs. That is exact (``mj_kinematics`` is a
function of ``qpos``), keeps memory flat (an ``MjData`` of these models
reserves a 13.6 MB arena and touches ~0.5 MB) and keeps the data in cache:
measured, the kinematics loop runs ~3x faster over one ``MjData`` than over
1000 of them.

Autoreset follows :class:`gymnasium.vector.SyncVectorEnv` for the three
:class:`~gymnasium.vector.AutoresetMode`\ s (``NEXT_STEP`` by default); infos
are batched the Gymnasium way, a dict of ``(N,)`` arrays with a ``_key`` mask.
``reset(seed=s)`` seeds env i with ``s + i``, and every env draws its start
state and target from its own generator in the same order as
:meth:`ArmReachEnv.reset <rcc_gym.envs.reach.ArmReachEnv.reset>`.

The batched filters are ``"rcc"``, ``"intuitive"``, ``"clip"`` and the raw arm
(``None``/``"none"``); ``"qp"`` and ``"mink"`` solve one problem per env: use
``vectorization_mode="sync"`` for them.

A :class:`StartPool` (``start_pool=``) makes a share of the resets replay
given episodes (start and target configurations) instead of drawing new
ones: a training curriculum (``train.curriculum`` fills it with the starts
that a greedy controller misses). Evaluations use envs without one.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rcc_gym.control import Obstacles, RccFilter
from rcc_gym.control.limits import FloatArray
from rcc_gym.envs.reach import COST_KINDS, VIOLATION_TOLERANCE, ArmReachEnv, outside
from rcc_gym.errors import InvalidActionError, InvalidConfigError, InvalidStateError
from rcc_gym.robots.kinematics import DISTANCE_HORIZON, pair_normals, points_in_body_frames

BATCHED_FILTERS = ("none", "clip", "intuitive", "rcc")
"""Filters that :class:`ArmReachVectorEnv` runs batched."""

Seeds = int | Sequence[int | None] | None


@dataclass(frozen=True)
class StartPool:
    """Episodes that a reset replays with probability ``fraction`` (otherwise it draws a new one).

    Attributes:
        starts: start configurations [rad], (P, n).
        target_configurations: the configurations [rad] whose end effector is
            each episode's target, (P, n).
        fraction: probability in [0, 1] that a reset draws from the pool
            (uniformly, from the env's own generator).
    """

    starts: FloatArray
    target_configurations: FloatArray
    fraction: float


class ArmReachVectorEnv(VectorEnv):
    r"""``num_envs`` arm-reaching envs stepped in one batch (see the module docstring).

    Args:
        num_envs: number of envs ``N >= 1``.
        robot: ``"3r"``, ``"7r"``, ``"7r_wall"``, or ``None`` for your own arm
            (as :func:`~rcc_gym.envs.registration.make_env`).
        safety_filter: one of :data:`BATCHED_FILTERS`, or ``None`` (the raw arm).
        filter_kwargs: options of :class:`~rcc_gym.control.RccFilter`, over the
            paper's for that arm (:data:`~rcc_gym.envs.registration.PAPER_FILTER_OPTIONS`).
        max_episode_steps: truncation after this many steps, ``None`` for never.
        autoreset_mode: as :class:`gymnasium.vector.SyncVectorEnv`.
        start_pool: episodes that resets without ``options`` replay
            (:class:`StartPool`), or ``None`` (every reset draws anew).
        env_kwargs: the arguments of :func:`~rcc_gym.envs.registration.make_env`
            for the arm (``model_path``, ...) and of :class:`ArmReachEnv`
            (``action_type``, ``dt``, ...). ``render_mode`` may be ``None`` or
            ``"rgb_array"`` (one frame per env).

    Attributes:
        q, v: joint positions [rad] and last commands [rad/s] of every env, (N, n).
        target: every env's target [m], (N, m).
        target_configuration: the configuration each env's target was drawn
            from [rad], (N, n) (as ``ArmReachEnv.target_configuration``); NaN
            rows for envs whose target came from ``options["target"]``.
        timings: wall time [s] spent in the filter and in MuJoCo since
            construction, and the number of batched steps (for benchmarks; kept
            out of ``info``).
    """

    def __init__(
        self,
        num_envs: int,
        robot: str | None = "3r",
        safety_filter: str | None = "rcc",
        filter_kwargs: dict[str, Any] | None = None,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        start_pool: StartPool | None = None,
        **env_kwargs: Any,
    ) -> None:
        from rcc_gym.envs.registration import PAPER_FILTER_OPTIONS, make_env

        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise InvalidConfigError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, int | np.integer)
            or max_episode_steps < 1
        ):
            raise InvalidConfigError(f"max_episode_steps must be an integer >= 1 or None, got {max_episode_steps!r}")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError as exc:
            modes = [m.value for m in AutoresetMode]
            raise InvalidConfigError(f"autoreset_mode must be one of {modes}, got {autoreset_mode!r}") from exc
        name = "none" if safety_filter is None else safety_filter
        if name not in BATCHED_FILTERS:
            raise InvalidConfigError(
                f"safety_filter must be one of {BATCHED_FILTERS} or None for the batched env, got {safety_filter!r}; "
                "'qp' and 'mink' solve one problem per env: use gym.make_vec(..., vectorization_mode='sync')"
            )
        if env_kwargs.get("render_mode") not in (None, "rgb_array"):
            raise InvalidConfigError(f"render_mode must be None or 'rgb_array', got {env_kwargs['render_mode']!r}")

        # One ArmReachEnv holds the validated configuration: model, limits, spaces, settings.
        arm = make_env(robot, None, **env_kwargs)
        if not isinstance(arm, ArmReachEnv):  # pragma: no cover - make_env(..., None) returns the bare arm
            raise InvalidConfigError(f"expected an ArmReachEnv, got {arm!r}")
        self.arm = arm
        self.filter_name = name
        self.filter: RccFilter | None = None
        if name in ("rcc", "intuitive"):
            options = PAPER_FILTER_OPTIONS.get(robot, {}) if robot is not None else {}
            options = options | (filter_kwargs or {})
            if name == "intuitive":
                options = {"scheme": "algorithm1"} | options
            self.filter = RccFilter(arm.limits, arm.dt, **options)

        self.start_pool = self._check_pool(start_pool)
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = arm.render_mode
        self.metadata = dict(arm.metadata)
        self.metadata["autoreset_mode"] = self.autoreset_mode
        self.single_observation_space = arm.observation_space
        self.single_action_space = arm.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        self._setup_state()
        self.timings = {"filter": 0.0, "kinematics": 0.0, "steps": 0}

    # -- state and buffers -------------------------------------------------------------

    def _setup_state(self) -> None:
        arm, kin, model = self.arm, self.arm.kinematics, self.arm.model
        big_n, n, m, nv = self.num_envs, arm.n, arm.m, model.nv
        self.n, self.m = n, m
        self.pairs = kin.pairs
        p = len(self.pairs)
        self._p = p
        self._data = mujoco.MjData(model)
        self._scratch = mujoco.MjData(model)
        self._site = kin.site
        self._task_axes = kin.task_axes
        self._pair_geoms = [(int(g), int(o)) for g, o in self.pairs]
        self._pair_bodies = model.geom_bodyid[self.pairs[:, 0]] if p else np.zeros(0, dtype=int)
        self._pair_body_ids = [int(b) for b in self._pair_bodies]
        # what the filter needs at q(k)
        self._need_jac = arm.action_type != "joint_velocity"
        self._need_obstacles = self.filter is not None and p > 0

        # per-env state
        self.q = np.zeros((big_n, n))
        self.v = np.zeros((big_n, n))
        self.target = np.zeros((big_n, m))
        self.target_configuration = np.full((big_n, n), np.nan)
        self._totals = np.zeros((big_n, len(COST_KINDS)))
        self._elapsed = np.zeros(big_n, dtype=np.int64)
        self._autoreset = np.zeros(big_n, dtype=bool)
        self._rngs: list[np.random.Generator | None] = [None] * big_n
        self._rng_seeds: list[int | None] = [None] * big_n
        self._has_reset = False

        # kinematics at q(k), refreshed in place
        self._site_pos = np.zeros((big_n, 3))
        self._jac = np.zeros((big_n, 3, nv))
        self._dist = np.zeros((big_n, p))
        self._fromto = np.zeros((big_n, p, 6))
        self._pjac = np.zeros((big_n, p, 3, nv))
        self._xpos = np.zeros((big_n, model.nbody, 3))
        self._xmat = np.zeros((big_n, model.nbody, 9))
        self._normal = np.zeros((big_n, p, 3))
        self._pair_views: list | None = None
        self._local = np.zeros((big_n, p, 3))
        # scratch outputs (q_b, q_stop)
        self._fk = np.zeros((big_n, 3))
        self._stop_xpos = np.zeros((big_n, model.nbody, 3))
        self._stop_xmat = np.zeros((big_n, model.nbody, 9))
        if p:
            mujoco.mj_kinematics(model, self._data)
            self._obstacle_xpos = self._data.geom_xpos[self.pairs[:, 1]].copy()  # static geoms

    # -- MuJoCo loops ------------------------------------------------------------------

    def _refresh(self, envs: np.ndarray | range) -> None:
        """Kinematics at ``q(k)`` of the given envs into the ``(N, ...)`` buffers."""
        model, data = self.arm.model, self._data
        kinematics, com_pos, jac_site = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_jacSite
        geom_distance, jac = mujoco.mj_geomDistance, mujoco.mj_jac
        qpos, site_row, xpos, xmat = data.qpos[: self.n], data.site_xpos[self._site], data.xpos, data.xmat
        site, site_pos, jacs = self._site, self._site_pos, self._jac
        need_jac, need_obs = self._need_jac, self._need_obstacles
        need_com = need_jac or need_obs
        pairs, horizon, dist = self._pair_geoms, DISTANCE_HORIZON, self._dist
        rows = self.q if isinstance(envs, range) else self.q[envs]
        views = self._views() if need_obs else None
        for i, qi in zip(envs, rows, strict=True):
            qpos[:] = qi
            kinematics(model, data)
            if need_com:
                com_pos(model, data)
            if need_jac:
                jac_site(model, data, jacs[i], None, site)
            site_pos[i] = site_row
            if views is not None:
                d_i = dist[i]
                for k, (g, o, body, ft, point, pj) in enumerate(views[i]):
                    d_i[k] = geom_distance(model, data, g, o, horizon, ft)
                    jac(model, data, pj, None, point, body)
                self._xpos[i] = xpos
                self._xmat[i] = xmat
            elif pairs:
                dist[i] = [geom_distance(model, data, g, o, horizon, None) for g, o in pairs]
        if need_obs:
            self._pair_geometry(envs)

    def _views(self) -> list[list[tuple[int, int, int, np.ndarray, np.ndarray, np.ndarray]]]:
        """Per env and pair: geoms, body, and the views MuJoCo writes ``fromto`` and ``J_p(A)`` into."""
        if self._pair_views is None:
            self._pair_views = [
                [
                    (g, o, body, self._fromto[i, k], self._fromto[i, k, :3], self._pjac[i, k])
                    for k, ((g, o), body) in enumerate(zip(self._pair_geoms, self._pair_body_ids, strict=True))
                ]
                for i in range(self.num_envs)
            ]
        return self._pair_views

    def _pair_geometry(self, envs: np.ndarray | range) -> None:
        """Normals and closest points in body frames, as :meth:`ArmKinematics.obstacle_pairs`."""
        sel = slice(None) if isinstance(envs, range) and len(envs) == self.num_envs else np.asarray(envs)
        point = self._fromto[sel, :, :3]
        self._normal[sel] = pair_normals(self._dist[sel], self._fromto[sel], self._obstacle_xpos)
        bodies = self._pair_bodies
        self._local[sel] = points_in_body_frames(point, self._xpos[sel][:, bodies], self._xmat[sel][:, bodies])

    def _forward(self, q_b: FloatArray) -> FloatArray:
        """End-effector task coordinates at ``q_b`` (N, n) [m], shape (N, m) (scratch data)."""
        model, scratch, kinematics = self.arm.model, self._scratch, mujoco.mj_kinematics
        qpos, site_row = scratch.qpos[: self.n], scratch.site_xpos[self._site]
        out = self._fk
        for out_i, qi in zip(out, q_b, strict=True):
            qpos[:] = qi
            kinematics(model, scratch)
            out_i[:] = site_row
        return out[:, self._task_axes]

    def _positions_at(self, q_s: FloatArray) -> FloatArray:
        """Positions of the pairs' closest points A at ``q_s`` (N, n) [m], shape (N, p, 3)."""
        model, scratch, kinematics = self.arm.model, self._scratch, mujoco.mj_kinematics
        qpos, xpos, xmat = scratch.qpos[: self.n], scratch.xpos, scratch.xmat
        out_pos, out_mat = self._stop_xpos, self._stop_xmat
        for pos_i, mat_i, qi in zip(out_pos, out_mat, q_s, strict=True):
            qpos[:] = qi
            kinematics(model, scratch)
            pos_i[:] = xpos
            mat_i[:] = xmat
        rot = out_mat[:, self._pair_bodies].reshape(len(q_s), self._p, 3, 3)
        return out_pos[:, self._pair_bodies] + np.einsum("...ij,...j->...i", rot, self._local)

    def _obstacles(self) -> Obstacles:
        """The pairs at ``q(k)`` of every env: views of the buffers, valid until the next refresh."""
        return Obstacles(
            self._dist,
            self._normal,
            self._pjac[..., : self.n],
            self._fromto[..., :3],
            self._positions_at,
            self.arm.kinematics.reach,
        )

    # -- resets --------------------------------------------------------------------

    def _check_pool(self, pool: StartPool | None) -> StartPool | None:
        if pool is None:
            return None
        if not isinstance(pool, StartPool):
            raise InvalidConfigError(f"start_pool must be a StartPool or None, got {type(pool).__name__}")
        lim, n = self.arm.limits, self.arm.n
        arrays = {}
        for name in ("starts", "target_configurations"):
            arr = np.asarray(getattr(pool, name), dtype=np.float64)
            if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != n:
                raise InvalidConfigError(f"start_pool.{name} must have shape (P >= 1, {n}), got {arr.shape}")
            if not np.all((arr >= lim.q_min) & (arr <= lim.q_max)):
                raise InvalidConfigError(f"start_pool.{name} must lie within the joint position limits")
            arrays[name] = arr.copy()
        if arrays["starts"].shape != arrays["target_configurations"].shape:
            raise InvalidConfigError("start_pool.starts and start_pool.target_configurations must have the same shape")
        fraction = pool.fraction
        if isinstance(fraction, bool) or not isinstance(fraction, int | float) or not 0.0 <= fraction <= 1.0:
            raise InvalidConfigError(f"start_pool.fraction must be a number in [0, 1], got {fraction!r}")
        return StartPool(arrays["starts"], arrays["target_configurations"], float(fraction))

    def _rng(self, i: int) -> np.random.Generator:
        rng = self._rngs[i]
        if rng is None:
            rng, seed = seeding.np_random()
            self._rngs[i], self._rng_seeds[i] = rng, seed
        return rng

    def _reset_envs(self, envs: np.ndarray, seeds: Sequence[int | None], options: dict[str, Any]) -> None:
        arm, kin, scratch, n = self.arm, self.arm.kinematics, self._scratch, self.n
        q_opt = arm._check_vector("options['q']", options["q"], n) if "q" in options else None
        t_opt = arm._check_vector("options['target']", options["target"], self.m) if "target" in options else None
        for i, seed in zip(envs, seeds, strict=True):
            if seed is not None:
                self._rngs[i], self._rng_seeds[i] = seeding.np_random(seed)
            rng = self._rng(i)
            pool = self.start_pool
            if pool is not None and q_opt is None and t_opt is None and rng.random() < pool.fraction:
                k = rng.integers(len(pool.starts))
                self.q[i], self.target_configuration[i] = pool.starts[k], pool.target_configurations[k]
                kin.update(scratch, pool.target_configurations[k])
                self.target[i] = kin.ee_position(scratch)
                continue
            q = q_opt if q_opt is not None else self.arm.free_configuration(rng)
            if t_opt is not None:
                target = t_opt
                self.target_configuration[i] = np.nan
            else:
                self.target_configuration[i] = self.arm.free_configuration(rng)
                kin.update(scratch, self.target_configuration[i])
                target = kin.ee_position(scratch)
            self.q[i], self.target[i] = q, target
        self.v[envs] = 0.0
        self._totals[envs] = 0.0
        self._elapsed[envs] = 0
        self._autoreset[envs] = False
        start = time.perf_counter()
        self._refresh(envs)
        self.timings["kinematics"] += time.perf_counter() - start

    def reset(self, *, seed: Seeds = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]``), as :meth:`SyncVectorEnv.reset`.

        ``seed``: ``None`` (each env keeps its generator, or gets a random one),
        an int ``s`` (env i gets ``s + i``) or one seed per env. The other
        ``options`` (``"q"``, ``"target"``) apply to every env reset.
        """
        big_n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * big_n
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(big_n)]
        else:
            seeds = list(seed)  # type: ignore[arg-type]
            if len(seeds) != big_n:
                raise InvalidConfigError(f"seed: a list of seeds must have num_envs={big_n} entries, got {len(seeds)}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            envs = np.arange(big_n)
        else:
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (big_n,):
                raise InvalidConfigError(
                    f"options['reset_mask'] must be a bool array of shape ({big_n},), got {mask!r}"
                )
            if not mask.any():
                raise InvalidConfigError("options['reset_mask'] must have at least one True entry")
            envs = np.flatnonzero(mask)
        self._reset_envs(envs, [seeds[i] for i in envs], options)
        self._has_reset = True
        reset = np.zeros(big_n, dtype=bool)
        reset[envs] = True
        zeros = np.zeros((big_n, len(COST_KINDS)))
        return self._observations(), self._infos(reset, zeros, self._distances())

    # -- steps ---------------------------------------------------------------------

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env with its row of ``actions`` (N, action dim), autoresetting as SyncVectorEnv."""
        if not self._has_reset:
            raise gym.error.ResetNeeded("Cannot call step() before reset()")
        act = self._check_actions(actions)
        big_n = self.num_envs
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            resetting = self._autoreset.copy()
        else:
            if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
                ended = np.flatnonzero(self._autoreset).tolist()
                raise gym.error.ResetNeeded(
                    f"envs {ended} ended; with autoreset_mode=DISABLED, reset them first: "
                    "reset(options={'reset_mask': mask})"
                )
            resetting = np.zeros(big_n, dtype=bool)
        stepping = ~resetting
        everyone = bool(stepping.all())

        start = time.perf_counter()
        command, filter_info = self._command(act)
        if not np.all(np.isfinite(command)):
            raise InvalidActionError("the joint command is not finite")  # never from the filter
        mid = time.perf_counter()

        # execute (27) for the stepping envs; the resetting ones keep their state until reset
        lim, dt, tol = self.arm.limits, self.arm.dt, VIOLATION_TOLERANCE
        acc = (command - self.v) / dt
        q_before = self.q.copy() if self.arm.joint_shaping else self.q
        q_next = self.q + command * dt
        if everyone:
            self.q, self.v = q_next, command
            envs: np.ndarray | range = range(big_n)
        else:
            envs = np.flatnonzero(stepping)
            self.q[envs], self.v[envs] = q_next[envs], command[envs]
        self._refresh(envs)
        self.timings["kinematics"] += time.perf_counter() - mid
        self.timings["filter"] += mid - start
        self.timings["steps"] += 1

        costs = np.stack(
            [
                outside(q_next, lim.q_min, lim.q_max, tol["position"]),
                outside(command, lim.v_min, lim.v_max, tol["velocity"]),
                outside(acc, lim.a_min, lim.a_max, tol["acceleration"]),
                np.any(self._dist < -tol["collision"], axis=-1).astype(np.float64),
            ],
            axis=-1,
        )
        if not everyone:
            costs[resetting] = 0.0
        self._totals += costs
        self._elapsed[stepping] += 1
        distance = self._distances()
        reward = -self.arm.distance_weight * distance + self.arm.success_bonus * (distance < self.arm.success_radius)
        if self.arm.joint_shaping:  # NaN rows (targets given to reset) have no q*: no shaping
            progress = np.linalg.norm(q_before - self.target_configuration, axis=-1)
            progress -= np.linalg.norm(self.q - self.target_configuration, axis=-1)
            reward = reward + self.arm.joint_shaping * np.nan_to_num(progress)
        rewards = np.where(stepping, reward, 0.0)
        terminated = stepping & (self.arm.terminate_on_collision & (costs[:, 3] > 0.0))
        truncated = np.zeros(big_n, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = stepping & (self._elapsed >= self.max_episode_steps)
        extra = filter_info
        if self._p:
            extra = {"min_obstacle_distance": self._dist.min(axis=-1)} | filter_info
        done = terminated | truncated

        if resetting.any():  # NEXT_STEP: these envs reset instead of stepping
            self._reset_envs(np.flatnonzero(resetting), [None] * int(resetting.sum()), {})
            distance = self._distances()
        everyone_mask = np.ones(big_n, dtype=bool)
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            final_obs = self._observations()
            final_info = self._infos(done, costs, distance, extra)
            ended = np.flatnonzero(done)
            self._reset_envs(ended, [None] * len(ended), {})
            costs[done] = 0.0
            obs = self._observations()
            finals = np.full(big_n, None, dtype=object)
            for i in ended:
                finals[i] = final_obs[i]
            infos = {
                "final_obs": finals,
                "_final_obs": done.copy(),
                "final_info": final_info,
                "_final_info": done.copy(),
            }
            infos |= self._infos(everyone_mask, costs, self._distances(), extra, ~done)
        else:
            obs = self._observations()
            infos = self._infos(everyone_mask, costs, distance, extra, stepping)
        self._autoreset = done.copy() if self.autoreset_mode != AutoresetMode.SAME_STEP else np.zeros(big_n, bool)
        return obs, rewards, terminated, truncated, infos

    def _check_actions(self, actions: Any) -> FloatArray:
        """Validated float64 copy of ``actions``, clipped to [-1, 1] (as :meth:`ArmReachEnv.check_action`)."""
        arr = np.asarray(actions)
        expected = self.action_space.shape
        if arr.dtype.kind not in "fiu":
            raise InvalidActionError(f"actions must be a real-valued array, got dtype {arr.dtype}")
        if arr.shape != expected:
            raise InvalidActionError(
                f"actions must have shape {expected} (num_envs, {self.arm.action_type}), got {arr.shape}"
            )
        arr = arr.astype(np.float64)
        if not np.all(np.isfinite(arr)):
            bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=-1)).tolist()
            raise InvalidActionError(f"actions must be finite; rows {bad} are not")
        return np.clip(arr, -1.0, 1.0, out=arr)

    def _command(self, act: FloatArray) -> tuple[FloatArray, dict[str, np.ndarray]]:
        """Joint commands (N, n) [rad/s] for validated actions, and the filter's info entries."""
        arm, lim = self.arm, self.arm.limits
        kind = arm.action_type
        jac = self._jac[:, self._task_axes, : self.n] if kind != "joint_velocity" else None
        if self.filter is None:
            raw = arm.raw_command(act, jac)
            if self.filter_name == "clip":
                raw = np.clip(raw, lim.v_min, lim.v_max)
            return raw, {}
        obstacles = self._obstacles() if self._need_obstacles else None
        if kind == "operational":
            target = self._site_pos[:, self._task_axes] + act * arm.ee_speed * arm.dt
            res = self.filter.operational(self.q, self.v, jac, target, self._forward, obstacles)
        elif kind == "hybrid":  # as SafetyFilter: ẋ + J·v_q, with v_q in the null space
            xdot, v_q = arm.hybrid_request(act, jac)
            target = self._site_pos[:, self._task_axes] + xdot * arm.dt
            res = self.filter.operational(self.q, self.v, jac, target, self._forward, obstacles, null_velocity=v_q)
        else:
            v_des = arm.joint_velocity_request(act)
            res = self.filter.joint_velocity(self.q, self.v, v_des, obstacles)
        info = {
            "filter_p": res.p,
            "filter_braking": res.braking.sum(axis=-1, dtype=np.int64),
            "filter_triggered": res.triggered.sum(axis=-1, dtype=np.int64),
            "filter_fallback": res.fallback.astype(bool),
            "filter_incompatible": res.incompatible.astype(bool),
        }
        return res.command, info

    # -- outputs -------------------------------------------------------------------

    def _distances(self) -> FloatArray:
        return np.linalg.norm(self.target - self._site_pos[:, self._task_axes], axis=-1)

    def _observations(self) -> np.ndarray:
        x = self._site_pos[:, self._task_axes]
        obs = np.concatenate([self.q, self.v, x, self.target, self.target - x], axis=-1).astype(np.float32)
        space = self.single_observation_space
        return np.clip(obs, space.low, space.high, out=obs)

    def _infos(
        self,
        envs: np.ndarray,
        costs: FloatArray,
        distance: FloatArray,
        extra: dict[str, np.ndarray] | None = None,
        extra_envs: np.ndarray | None = None,
    ) -> dict[str, Any]:
        """Batched info of the envs in ``envs`` (bool (N,)), as :meth:`VectorEnv._add_info` builds it.

        Entries of the other envs are zero with a False ``_key`` mask; a key that
        no env reports is left out. ``costs``
        (N, 4) must be zero for an env that was reset. ``extra`` (filter and
        obstacle entries of a step) belongs to the envs in ``extra_envs``.
        """
        infos: dict[str, Any] = {}

        def put(key: str, values: np.ndarray, where: np.ndarray) -> None:
            if where.all():
                infos[key], infos[f"_{key}"] = values.copy(), where.copy()
                return
            if not where.any():
                return  # no env reports this key (e.g. every env was reset)
            arr = np.zeros(self.num_envs, dtype=values.dtype)
            arr[where] = values[where]
            infos[key], infos[f"_{key}"] = arr, where.copy()

        totals = self._totals
        put("distance", distance, envs)
        put("is_success", distance < self.arm.success_radius, envs)
        put("cost", costs[:, 0] + costs[:, 1] + costs[:, 2] + costs[:, 3], envs)
        for k, kind in enumerate(COST_KINDS):
            put(f"cost_{kind}", costs[:, k], envs)
        put("episode_cost", totals[:, 0] + totals[:, 1] + totals[:, 2] + totals[:, 3], envs)
        for k, kind in enumerate(COST_KINDS):
            put(f"episode_cost_{kind}", totals[:, k], envs)
        for key, values in (extra or {}).items():
            put(key, values, envs if extra_envs is None else extra_envs)
        return infos

    # -- the rest of the VectorEnv API -----------------------------------------------------

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
        """Seeds of the envs' generators (``-1`` never happens: each is seeded here)."""
        return tuple(self._rng_seeds)

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:  # type: ignore[override]
        """The envs' generators, as :attr:`SyncVectorEnv.np_random`."""
        return tuple(self._rng(i) for i in range(self.num_envs))

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One ``rgb_array`` frame per env (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        arm, frames = self.arm, []
        for i in range(self.num_envs):
            arm.q, arm.target = self.q[i].copy(), self.target[i].copy()
            arm._show_target()  # sets the target marker and the arm's kinematics at q
            frames.append(arm.render())
        return tuple(frames)

    def set_state(self, q: FloatArray, v: FloatArray | None = None) -> None:
        """Set every env's joint positions (N, n) [rad] and velocities [rad/s] from outside."""
        q = np.array(q, dtype=np.float64)
        v = np.zeros_like(q) if v is None else np.array(v, dtype=np.float64)
        shape = (self.num_envs, self.n)
        if q.shape != shape or v.shape != shape or not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise InvalidStateError(f"q and v must be finite arrays of shape {shape}, got {q.shape} and {v.shape}")
        self.q, self.v = q, v
        self._refresh(range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        """Close the renderer."""
        self.arm.close()


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> ArmReachVectorEnv:
    """The ``vector_entry_point`` of the registered ids: ``gym.make_vec(id, N, vectorization_mode=...)``."""
    return ArmReachVectorEnv(num_envs, **kwargs)

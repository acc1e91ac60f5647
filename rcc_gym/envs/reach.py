r"""Reaching environments for MuJoCo arms driven at the joint-velocity level.

The env is an ideal kinematic arm at the paper's ``dt = 0.01 s``: each step
executes a joint-velocity command ``v`` as ``q ← q + v·dt`` (27), then MuJoCo
computes positions, Jacobians and distances. There are no dynamics. What
turns an action into ``v`` is either the raw mapping of this env (no
constraint at all, for comparison) or the safety filter wrapped around it
(:class:`rcc_gym.wrappers.SafetyFilter`), which hands ``v`` to :meth:`ArmReachEnv.execute`.

Action space
    ``action_type="operational"`` (default): ``Box(-1, 1, (m,), float32)``, an
    end-effector velocity ``ẋ = ee_speed·a`` [m/s] (m = 2 for the planar arm:
    x, y; m = 3 otherwise). ``"joint_velocity"``: ``Box(-1, 1, (n,), float32)``,
    ``v = a·v_max`` for ``a > 0`` and ``-a·v_min`` for ``a < 0`` [rad/s].
    ``"hybrid"``: ``Box(-1, 1, (m + n,), float32)``, both at once: an
    end-effector velocity ``ẋ`` (the first ``m`` entries) on top of a joint
    velocity ``v_q`` (the last ``n``), ``v = v_q + J⁺ẋ`` — the joint part picks
    the posture, which end-effector actions leave to the inverse kinematics. Actions
    outside the box are clipped; NaN/inf, a wrong shape or a non-real dtype
    raise :class:`~rcc_gym.errors.InvalidActionError` and leave the state unchanged.
    The raw arm maps an operational action with a damped pseudo-inverse
    ``v = Jᵀ(JJᵀ + λ²I)⁻¹ẋ``, ``λ = 1e-3``, and nothing else (a hybrid one
    adds ``v_q``).

Observation space (``Box(-b, b, (2n + 3m,), float32)``, ``b`` from :data:`OBS_BOUNDS`)

    ====================  =====================================  ========
    index                 meaning                                unit
    ====================  =====================================  ========
    ``0 : n``             joint positions ``q``                  rad
    ``n : 2n``            joint velocities (last command) ``v``  rad/s
    ``2n : 2n+m``         end-effector position ``x``            m
    ``2n+m : 2n+2m``      target position ``x*``                 m
    ``2n+2m : 2n+3m``     ``x* - x``                             m
    ====================  =====================================  ========

Reward
    ``-distance_weight·‖x* - x‖ + success_bonus·[‖x* - x‖ < success_radius]``,
    a Python float (``success_bonus`` is 0 by default: the reward is the
    negative distance [m]). With ``joint_shaping = w`` (0 by default) a
    training aid is added: ``w·(‖q(k) − q*‖ − ‖q(k+1) − q*‖)``, the step's
    progress toward the configuration ``q*`` the target was drawn from
    (``target_configuration``; none for a target given to ``reset``). It is
    the difference of a potential, so an episode's undiscounted return
    changes by a term that depends on its first and last states only.

Cost (Safety-Gymnasium style, in ``info``)
    ``cost_position``, ``cost_velocity``, ``cost_acceleration``,
    ``cost_collision``: 1.0 when the executed motion of this step breaks that
    limit (beyond :data:`VIOLATION_TOLERANCE`), else 0.0; ``cost`` is their sum;
    ``episode_cost`` and ``episode_cost_<kind>`` are running totals. A
    collision is a link capsule at negative signed distance from an obstacle.
    The raw arm is ideal: it executes whatever it is sent and the step is
    counted; with ``terminate_on_collision=True`` a collision ends the episode.
    ``info["is_success"]`` is ``‖x* - x‖ < success_radius``.

Starting state
    At rest, joint positions uniform in the inner ``1 - 2·start_margin`` of
    every range, every link at least ``clearance`` from obstacles. The target
    is the end effector of another such configuration (so it is reachable
    without collision; that configuration is ``env.unwrapped.target_configuration``),
    seeded from ``np_random``. ``reset(options={"q": ..., "target": ...})``
    sets either explicitly.

Episode end
    Truncation at ``max_episode_steps`` (300 at registration, 3 s);
    termination only on a collision when ``terminate_on_collision``.

Arguments:
    Those of :class:`ArmReachEnv`, passed through ``gym.make(id, ...)``, plus
    ``safety_filter`` and ``filter_kwargs`` (:func:`rcc_gym.envs.make_env`).
    For vectorised training with SB3's ``SubprocVecEnv``, name the env as
    ``"rcc_gym:RCC-7R-Wall-v0"`` so that the worker processes import the package.

Version history
    v0: first release (kinematic arms, Safety-Gymnasium cost keys, the paper's filter).
"""

from __future__ import annotations

import numbers
from typing import Any, Literal

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from rcc_gym.control import JointLimits, Obstacles
from rcc_gym.control.ivk import weighted_solve
from rcc_gym.control.limits import FloatArray
from rcc_gym.errors import InvalidActionError, InvalidConfigError, InvalidStateError
from rcc_gym.robots.kinematics import ArmKinematics
from rcc_gym.robots.specs import RobotSpec

ActionType = Literal["operational", "joint_velocity", "hybrid"]
ACTION_TYPES: tuple[ActionType, ...] = ("operational", "joint_velocity", "hybrid")

VIOLATION_TOLERANCE = {"position": 1e-9, "velocity": 1e-9, "acceleration": 1e-6, "collision": 0.0}
"""Slack before a step counts as a violation: [rad], [rad/s], [rad/s²], [m].

It absorbs floating-point rounding of the integration and of the filter's
bounds (a few ulps; the acceleration is a difference divided by ``dt``).
"""

OBS_BOUNDS = (4 * np.pi, 100.0, 10.0)
"""Observation bounds: joint positions [rad], joint velocities [rad/s], positions [m].

Far beyond anything a compliant arm reaches; only the raw arm, driven through a
singularity, can exceed them, and its observation is then clipped to them.
"""

COST_KINDS = ("position", "velocity", "acceleration", "collision")
RAW_DAMPING = 1e-3


class ArmReachEnv(gym.Env[np.ndarray, np.ndarray]):
    """Reach a target with the end effector of a kinematic arm (see the module docstring).

    Args:
        robot: the arm (:mod:`rcc_gym.robots.specs`).
        action_type: ``"operational"``, ``"joint_velocity"`` or ``"hybrid"``.
        dt: control period [s].
        ee_speed: end-effector speed [m/s] of a unit operational action; the robot's by default.
        distance_weight: reward weight of the distance to the target [1/m].
        success_bonus: reward added on every step that ends within ``success_radius``.
        joint_shaping: reward weight [1/rad] of the progress toward the target's configuration (above).
        success_radius: distance [m] below which ``is_success`` is true.
        start_margin: fraction of each joint range kept free at reset, in [0, 0.5).
        clearance: distance [m] from obstacles of the start and target configurations.
        terminate_on_collision: end the episode when a link penetrates an obstacle.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        width, height: size of rendered frames [px].
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(
        self,
        robot: RobotSpec,
        action_type: ActionType = "operational",
        dt: float = 0.01,
        ee_speed: float | None = None,
        distance_weight: float = 1.0,
        success_bonus: float = 0.0,
        joint_shaping: float = 0.0,
        success_radius: float = 0.02,
        start_margin: float = 0.1,
        clearance: float = 0.05,
        terminate_on_collision: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        if action_type not in ACTION_TYPES:
            raise InvalidConfigError(f"action_type must be one of {ACTION_TYPES}, got {action_type!r}")
        if not (isinstance(dt, numbers.Real) and not isinstance(dt, bool) and np.isfinite(dt) and 0.0 < dt <= 1.0):
            raise InvalidConfigError(f"dt must be a number in (0, 1] s, got {dt!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidConfigError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        if not 0.0 <= start_margin < 0.5:
            raise InvalidConfigError(f"start_margin must be in [0, 0.5), got {start_margin!r}")
        self.robot = robot
        self.action_type: ActionType = action_type
        self.dt = float(dt)
        self.ee_speed = float(robot.ee_speed if ee_speed is None else ee_speed)
        if not self.ee_speed > 0.0:
            raise InvalidConfigError(f"ee_speed must be > 0 m/s, got {ee_speed!r}")
        self.distance_weight = float(distance_weight)
        self.success_bonus = float(success_bonus)
        if not np.isfinite(self.success_bonus):
            raise InvalidConfigError(f"success_bonus must be a finite number, got {success_bonus!r}")
        self.joint_shaping = float(joint_shaping)
        if not np.isfinite(self.joint_shaping):
            raise InvalidConfigError(f"joint_shaping must be a finite number, got {joint_shaping!r}")
        self.success_radius = float(success_radius)
        self.start_margin = float(start_margin)
        self.clearance = float(clearance)
        self.terminate_on_collision = bool(terminate_on_collision)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}

        try:
            self.model = mujoco.MjModel.from_xml_path(robot.model_path)
        except (ValueError, OSError) as exc:
            raise InvalidConfigError(f"model_path: cannot load {robot.model_path!r}: {exc}") from exc
        self.data = mujoco.MjData(self.model)
        self._sample_data = mujoco.MjData(self.model)  # scratch for start/target sampling
        self.kinematics = ArmKinematics(self.model, robot.ee_site, robot.task_axes, robot.obstacle_geoms)
        self.limits: JointLimits = self.kinematics.joint_limits(robot.velocity_limits, robot.acceleration_limits)
        self.n = self.limits.n
        self.m = len(robot.task_axes)
        self._target_mocap = self.model.body("target").mocapid[0] if _has_body(self.model, "target") else -1

        act_dim = {"operational": self.m, "joint_velocity": self.n, "hybrid": self.m + self.n}[action_type]
        self.action_space = spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
        bound = np.concatenate(
            [np.full(self.n, OBS_BOUNDS[0]), np.full(self.n, OBS_BOUNDS[1]), np.full(3 * self.m, OBS_BOUNDS[2])]
        ).astype(np.float32)
        self.observation_space = spaces.Box(-bound, bound, dtype=np.float32)

        self.q = np.zeros(self.n)
        self.v = np.zeros(self.n)
        self.target = np.zeros(self.m)
        self.target_configuration: FloatArray | None = None
        """Joint positions [rad] whose end effector is the target, when ``reset`` drew it; else ``None``."""
        self._totals = dict.fromkeys(COST_KINDS, 0.0)
        self._renderer: mujoco.Renderer | None = None
        self._viewer: Any = None
        self.kinematics.update(self.data, self.q)
        self._pairs_at_q: tuple[FloatArray, FloatArray] | None = None  # (distances, fromto) at q

    # -- the Gymnasium API ------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        options = options or {}
        q = (
            self._check_vector("options['q']", options["q"], self.n)
            if "q" in options
            else self.free_configuration(self.np_random)
        )
        if "target" in options:
            target = self._check_vector("options['target']", options["target"], self.m)
            self.target_configuration = None
        else:
            self.target_configuration = self.free_configuration(self.np_random)
            target = self.kinematics.forward(self.target_configuration)
        self.q, self.v, self.target = q.copy(), np.zeros(self.n), target.copy()
        self._totals = dict.fromkeys(COST_KINDS, 0.0)
        self.kinematics.update(self.data, self.q)
        self._pairs_at_q = None
        self._show_target()
        return self._observation(), self._info(dict.fromkeys(COST_KINDS, 0.0))

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Execute the raw (unfiltered) command of ``action``."""
        return self.execute(self.raw_command(self.check_action(action)))

    def execute(self, v: FloatArray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Execute the joint-velocity command ``v`` [rad/s] for one period and account for it."""
        v = np.array(v, dtype=np.float64)
        if v.shape != (self.n,) or not np.all(np.isfinite(v)):
            raise InvalidActionError(f"joint command must be a finite array of shape ({self.n},), got {v!r}")
        lim, tol = self.limits, VIOLATION_TOLERANCE
        acc = (v - self.v) / self.dt
        q_next = self.q + v * self.dt
        self.kinematics.update(self.data, q_next)
        fromto = np.empty((len(self.kinematics.pairs), 6))
        distances = self.kinematics.distances(self.data, fromto) if len(fromto) else np.zeros(0)
        self._pairs_at_q = (distances, fromto)  # reused by obstacle_pairs() until the state changes
        costs = {
            "position": float(outside(q_next, lim.q_min, lim.q_max, tol["position"])),
            "velocity": float(outside(v, lim.v_min, lim.v_max, tol["velocity"])),
            "acceleration": float(outside(acc, lim.a_min, lim.a_max, tol["acceleration"])),
            "collision": float(bool(np.any(distances < -tol["collision"]))),
        }
        shaping = 0.0
        if self.joint_shaping and self.target_configuration is not None:
            before = np.linalg.norm(self.q - self.target_configuration)
            shaping = self.joint_shaping * (before - np.linalg.norm(q_next - self.target_configuration))
        self.q, self.v = q_next, v
        for kind, c in costs.items():
            self._totals[kind] += c
        info = self._info(costs)
        if distances.size:
            info["min_obstacle_distance"] = float(distances.min())
        reward = -self.distance_weight * info["distance"] + self.success_bonus * info["is_success"] + shaping
        terminated = self.terminate_on_collision and costs["collision"] > 0.0
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), bool(terminated), False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self.render_mode == "human":
            if self._viewer is None:
                from mujoco import viewer

                self._viewer = viewer.launch_passive(self.model, self.data)
            self._viewer.sync()
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        mujoco.mj_camlight(self.model, self.data)  # cameras and lights: not part of mj_kinematics
        self._renderer.update_scene(self.data, camera="overview")
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = state["_viewer"] = None
        return state

    # -- actions ------------------------------------------------------------------------

    def check_action(self, action: Any) -> np.ndarray:
        """Validated copy of ``action`` (float64, clipped to [-1, 1]); raises InvalidActionError."""
        arr = np.asarray(action)
        expected = self.action_space.shape
        if arr.dtype.kind not in "fiu":
            raise InvalidActionError(f"action must be a real-valued array, got dtype {arr.dtype}")
        if arr.shape != expected:
            raise InvalidActionError(f"action must have shape {expected} ({self.action_type}), got {arr.shape}")
        arr = arr.astype(np.float64)  # a copy: the caller's array is never edited
        if not np.all(np.isfinite(arr)):
            raise InvalidActionError(f"action must be finite, got {arr}")
        return np.clip(arr, -1.0, 1.0, out=arr)

    def joint_velocity_request(self, action: np.ndarray) -> FloatArray:
        """Joint velocity [rad/s] asked by a joint-velocity action in [-1, 1] (broadcasts over (..., n))."""
        return np.where(action > 0.0, action * self.limits.v_max, -action * self.limits.v_min)

    def ee_velocity_request(self, action: np.ndarray) -> FloatArray:
        """End-effector velocity [m/s] asked by an operational action in [-1, 1]."""
        return action * self.ee_speed

    def hybrid_request(self, action: np.ndarray, jacobian: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(ẋ + J·v_q, v_q)`` of a hybrid action (..., m + n), broadcasting.

        The end-effector velocity [m/s] that the command ``v_q + J⁺ẋ`` makes,
        the joint part's own motion included, and the joint part [rad/s].
        """
        v_q = self.joint_velocity_request(action[..., self.m :])
        return self.ee_velocity_request(action[..., : self.m]) + (jacobian @ v_q[..., None])[..., 0], v_q

    def raw_command(self, action: np.ndarray, jacobian: FloatArray | None = None) -> FloatArray:
        """The unconstrained command of the raw arm for validated actions [rad/s] (broadcasts over (..., a)).

        ``jacobian`` (..., m, n): the end-effector Jacobian, this env's at its state by default.
        """
        if self.action_type == "joint_velocity":
            return self.joint_velocity_request(action)
        if jacobian is None:
            jacobian = self.kinematics.ee_jacobian(self.data)
        if self.action_type == "hybrid":
            ee, joints = action[..., : self.m], action[..., self.m :]
            return raw_operational_command(jacobian, self.ee_velocity_request(ee)) + self.joint_velocity_request(joints)
        return raw_operational_command(jacobian, self.ee_velocity_request(action))

    # -- state -------------------------------------------------------------------------

    def obstacle_pairs(self) -> Obstacles | None:
        """The link/obstacle pairs at the current state, for the filter (``None`` without obstacles)."""
        if not len(self.kinematics.pairs):
            return None
        return self.kinematics.obstacle_pairs(self.data, self._pairs_at_q)

    @property
    def ee_position(self) -> FloatArray:
        """End-effector task coordinates [m]."""
        return self.kinematics.ee_position(self.data).copy()

    def set_state(self, q: FloatArray, v: FloatArray | None = None) -> None:
        """Set joint positions [rad] and the current velocity [rad/s] from outside.

        The state may break the limits (to test recovery); it must be finite.
        """
        q = self._check_vector("q", q, self.n, state=True)
        v = np.zeros(self.n) if v is None else self._check_vector("v", v, self.n, state=True)
        self.q, self.v = q.copy(), v.copy()
        self.kinematics.update(self.data, self.q)
        self._pairs_at_q = None

    def set_target(self, target: FloatArray) -> None:
        """Move the target [m] (task coordinates)."""
        self.target = self._check_vector("target", target, self.m, state=True).copy()
        self.target_configuration = None
        self._show_target()

    # -- helpers ------------------------------------------------------------------------

    def _observation(self) -> np.ndarray:
        x = self.kinematics.ee_position(self.data)
        obs = np.concatenate([self.q, self.v, x, self.target, self.target - x]).astype(np.float32)
        return np.clip(obs, self.observation_space.low, self.observation_space.high, out=obs)

    def _info(self, costs: dict[str, float]) -> dict[str, Any]:
        distance = float(np.linalg.norm(self.target - self.kinematics.ee_position(self.data)))
        info: dict[str, Any] = {"distance": distance, "is_success": distance < self.success_radius}
        info["cost"] = float(sum(costs.values()))
        for kind in COST_KINDS:
            info[f"cost_{kind}"] = costs[kind]
        info["episode_cost"] = float(sum(self._totals.values()))
        for kind in COST_KINDS:
            info[f"episode_cost_{kind}"] = self._totals[kind]
        return info

    def free_configuration(self, rng: np.random.Generator) -> FloatArray:
        """A configuration [rad] uniform in the inner ranges and ``clearance`` from obstacles, drawn from ``rng``."""
        lim = self.limits
        span = lim.q_max - lim.q_min
        lo, hi = lim.q_min + self.start_margin * span, lim.q_max - self.start_margin * span
        for _ in range(1000):
            q = rng.uniform(lo, hi)
            if not len(self.kinematics.pairs):
                return q
            self.kinematics.update(self._sample_data, q)
            if self.kinematics.distances(self._sample_data).min() > self.clearance:
                return q
        raise InvalidConfigError("no configuration clear of the obstacles found in 1000 draws")

    def _show_target(self) -> None:
        if self._target_mocap >= 0:
            pos = np.zeros(3)
            pos[self.kinematics.task_axes] = self.target
            self.data.mocap_pos[self._target_mocap] = pos
            self.kinematics.update(self.data, self.q)  # a mocap pose reaches xpos (rendering) via mj_kinematics

    def _check_vector(self, name: str, value: Any, size: int, state: bool = False) -> FloatArray:
        error = InvalidStateError if state else InvalidConfigError
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise error(f"{name} must be an array of numbers of shape ({size},), got {value!r}") from exc
        if arr.shape != (size,) or not np.all(np.isfinite(arr)):
            raise error(f"{name} must be a finite array of shape ({size},), got {value!r}")
        return arr


def outside(x: FloatArray, lo: FloatArray, hi: FloatArray, tol: float) -> FloatArray:
    """1.0 where a vector (..., n) leaves ``[lo - tol, hi + tol]`` on any joint, else 0.0; shape (...,)."""
    return ((x < lo - tol) | (x > hi + tol)).any(axis=-1).astype(np.float64)


def raw_operational_command(jacobian: FloatArray, xdot: FloatArray) -> FloatArray:
    r"""The raw arm's command [rad/s] for an end-effector velocity: ``Jᵀ(JJᵀ + λ²I)⁻¹ẋ``, ``λ = RAW_DAMPING``."""
    return weighted_solve(jacobian, np.ones(jacobian.shape[-1]), RAW_DAMPING, xdot)


def _has_body(model: mujoco.MjModel, name: str) -> bool:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0

r"""Reaching environments for MuJoCo arms driven at the joint-velocity level.

By default the env is an ideal kinematic arm at the paper's ``dt = 0.01 s``:
each step executes a joint-velocity command ``v`` as ``q ← q + v·dt`` (27),
then MuJoCo computes positions, Jacobians and distances. With
``dynamics="servo"`` the command goes instead to a joint-velocity servo in
front of the arm's MuJoCo physics (:class:`~rcc_gym.robots.servo.ServoArm`:
``servo="computed_torque"`` or ``"pd"``, ``servo_bandwidth`` [Hz],
``physics_dt`` [s], ``latency`` [periods]); the filter is then given the
servo's flat output and its own last command (:mod:`rcc_gym.control.servo`),
and the observation, the reward and the costs are those of the *measured* arm
(docs/dynamics.md). What turns an action into ``v`` is either the raw mapping
of this env (no constraint at all, for comparison) or the safety filter
wrapped around it (:class:`rcc_gym.wrappers.SafetyFilter`), which hands ``v``
to :meth:`ArmReachEnv.execute`.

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
    ``0 : n``             joint positions ``q`` (measured)       rad
    ``n : 2n``            joint velocities: the last command     rad/s
                          (measured ``q̇`` with ``"servo"``)
    ``2n : 2n+m``         end-effector position ``x``            m
    ``2n+m : 2n+2m``      target position ``x*``                 m
    ``2n+2m : 2n+3m``     ``x* - x``                             m
    ====================  =====================================  ========

    With ``observation_type="goal"`` (:class:`~rcc_gym.envs.goal.GoalArmReachEnv`,
    which ``gym.make`` builds for it) the observation is Gymnasium-Robotics'
    ``Dict``: ``observation`` ``[q, v]`` (float32, (2n,)), ``achieved_goal``
    ``x`` and ``desired_goal`` ``x*`` (float64 [m], (m,)), and the env has
    ``compute_reward(achieved_goal, desired_goal, info)``, the step's reward
    for any goals (batched over leading axes), for HER.

Reward
    ``-distance_weight·‖x* - x‖ + success_bonus·[‖x* - x‖ < success_radius]``,
    a Python float (``success_bonus`` is 0 by default: the reward is the
    negative distance [m]). ``reward_type="sparse"`` gives Gymnasium-Robotics'
    reward instead: ``-1`` on every step that ends outside ``success_radius``,
    ``0`` inside. With ``joint_shaping = w`` (0 by default) a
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
    every range, every link at least ``clearance`` from obstacles, or with
    ``start_keyframe`` the arm part of that keyframe of the model. The target
    is the end effector of another such configuration (so it is reachable
    without collision; that configuration is ``env.unwrapped.target_configuration``),
    seeded from ``np_random``. ``reset(options={"q": ..., "target": ...})``
    sets either explicitly.

Episode end
    Truncation at ``max_episode_steps`` (300 at registration, 3 s);
    termination only on a collision when ``terminate_on_collision``.

Options
    Those of :class:`ArmReachEnv`, passed through ``gym.make(id, ...)``, plus
    ``safety_filter`` and ``filter_kwargs`` (:func:`rcc_gym.envs.make_env`).
    For vectorised training with SB3's ``SubprocVecEnv``, name the env as
    ``"rcc_gym:RCC-7R-Wall-v0"`` so that the worker processes import the package.

Version history
    v0: first release (kinematic arms, Safety-Gymnasium cost keys, the paper's filter); the dynamic
    mode (``dynamics="servo"``) added as an option, the default unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from rcc_gym.control import JointLimits, Obstacles
from rcc_gym.control.limits import FloatArray
from rcc_gym.envs.arm_batch import (
    ACTION_TYPES,
    COST_KINDS,
    OBS_BOUNDS,
    RAW_DAMPING,
    VIOLATION_TOLERANCE,
    ActionType,
    ArmBatch,
    ObservationType,
    outside,
    raw_operational_command,
)
from rcc_gym.errors import InvalidActionError, InvalidConfigError
from rcc_gym.registry import VIEWERS
from rcc_gym.robots.kinematics import ArmKinematics
from rcc_gym.robots.specs import RobotSpec

__all__ = [
    "ACTION_TYPES",
    "COST_KINDS",
    "OBS_BOUNDS",
    "RAW_DAMPING",
    "VIOLATION_TOLERANCE",
    "ActionType",
    "ArmReachEnv",
    "outside",
    "raw_operational_command",
    "register_viewer",
]

_SETTINGS = (
    "robot",
    "action_type",
    "dt",
    "ee_speed",
    "reward_type",
    "distance_weight",
    "success_bonus",
    "joint_shaping",
    "success_radius",
    "start_margin",
    "clearance",
    "terminate_on_collision",
    "observation_type",
    "start_keyframe",
    "dynamics",
    "servo",
    "servo_bandwidth",
    "physics_dt",
    "latency",
    "filter_state",
    "model_error",
)


class ArmReachEnv(gym.Env[np.ndarray, np.ndarray]):
    """Reach a target with the end effector of a kinematic arm (see the module docstring).

    A batch of one (:class:`~rcc_gym.envs.arm_batch.ArmBatch`, ``self.batch``)
    behind the ``gym.Env`` API: the state, the costs, the reward and the
    observation are the batch's row 0.

    Args:
        robot: the arm (:mod:`rcc_gym.robots.specs`).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (MuJoCo's passive viewer, one frame per
            step, paced at ``metadata["render_fps"]``).
        width, height: size of rendered frames [px].
        task: the task's settings, keyword arguments of
            :class:`~rcc_gym.envs.arm_batch.ArmBatch` (their defaults are
            written there): ``action_type`` (``"operational"``,
            ``"joint_velocity"``, ``"hybrid"``), ``dt`` [s], ``ee_speed``
            [m/s], ``reward_type`` (``"dense"``, ``"sparse"``), ``distance_weight`` [1/m], ``success_bonus``,
            ``joint_shaping`` [1/rad], ``success_radius`` [m],
            ``start_margin``, ``clearance`` [m], ``terminate_on_collision``,
            ``observation_type`` (``"flat"``; ``"goal"`` is
            :class:`~rcc_gym.envs.goal.GoalArmReachEnv`'s), ``start_keyframe``.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}
    robot: RobotSpec
    action_type: ActionType
    dt: float
    ee_speed: float
    reward_type: str
    distance_weight: float
    success_bonus: float
    joint_shaping: float
    success_radius: float
    start_margin: float
    clearance: float
    terminate_on_collision: bool
    observation_type: ObservationType
    start_keyframe: int | str | None

    def __init__(
        self,
        robot: RobotSpec,
        *,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        **task: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidConfigError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        try:
            self.batch = ArmBatch(robot, 1, **task)
        except TypeError as exc:  # an unknown argument
            raise InvalidConfigError(f"env argument: {exc}") from exc
        b = self.batch
        if b.observation_type == "goal" and not hasattr(self, "compute_reward"):
            raise InvalidConfigError(
                "observation_type='goal' needs compute_reward: build GoalArmReachEnv (gym.make does), not ArmReachEnv"
            )
        for name in _SETTINGS:  # the task's settings, validated once by the batch
            setattr(self, name, getattr(b, name))
        self.model, self.kinematics = b.model, b.kinematics
        self.data = b.measured_kinematics.data  # holds the (measured) state's kinematics (row 0 is the only row)
        self.limits: JointLimits = b.limits
        self.n, self.m = b.n, b.m
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        self._target_mocap = target_mocap(self.model)
        self.action_space, self.observation_space = b.spaces()
        self._action_shape = (b.action_dim,)
        self._renderer: mujoco.Renderer | None = None
        self._viewer: Any = None

    # -- the state: row 0 of the batch ----------------------------------------------------

    @property
    def q(self) -> FloatArray:
        """Joint positions [rad], (n,) (a copy): measured, with ``dynamics="servo"``."""
        return self.batch.qpos[0].copy()

    @property
    def v(self) -> FloatArray:
        """The current joint velocity [rad/s], (n,) (a copy): the last command, or measured with ``"servo"``."""
        return self.batch.qvel[0].copy()

    @property
    def filter_input(self) -> tuple[FloatArray, FloatArray]:
        """``(q, v(k-1))`` as the filters see them (copies); with ``"servo"``: the flat output, the last command."""
        return self.batch.q[0].copy(), self.batch.v[0].copy()

    @property
    def target(self) -> FloatArray:
        """Target position [m] in task coordinates, (m,) (a copy)."""
        return self.batch.target[0].copy()

    @property
    def target_configuration(self) -> FloatArray | None:
        """Joint positions [rad] whose end effector is the target, when ``reset`` drew it; else ``None``."""
        qt = self.batch.target_configuration[0]
        return None if np.isnan(qt[0]) else qt.copy()

    @property
    def ee_position(self) -> FloatArray:
        """End-effector task coordinates [m] (a copy), of the measured arm."""
        return self.batch.measured_ee_position[0].copy()

    # -- the Gymnasium API ------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        options = options or {}
        b = self.batch
        q = b.check_start("options['q']", options["q"]) if "q" in options else None
        if q is None:
            q = b.start(self.np_random)
        if "target" in options:
            target = b.check_vector("options['target']", options["target"], (self.m,))
            target_configuration = np.full(self.n, np.nan)
        else:
            target_configuration = b.free_configuration(self.np_random)
            target = b.forward_one(target_configuration)
        b.set_rows(np.zeros(1, dtype=int), q, target, target_configuration)
        self._show_target()
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info(np.zeros(len(COST_KINDS)))

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Execute the raw (unfiltered) command of ``action``."""
        return self.execute(self.raw_command(self.check_action(action)))

    def execute(self, v: FloatArray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Execute the joint-velocity command ``v`` [rad/s] for one period and account for it."""
        return self.execute_command(np.array(v, dtype=np.float64))

    def execute_command(
        self, v: FloatArray, extra_info: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, float, bool, bool, dict]:
        """:meth:`execute` of a float64 command (n,), not copied (a filter's), ``extra_info`` added to the info."""
        if v.shape != (self.n,):
            raise InvalidActionError(f"joint command must be a finite array of shape ({self.n},), got {v!r}")
        try:
            record, reward, terminated = self.batch.execute_one(v)
        except InvalidActionError:
            raise InvalidActionError(f"joint command must be a finite array of shape ({self.n},), got {v!r}") from None
        info = self._info_of(record)
        if self.batch.num_pairs:
            info["min_obstacle_distance"] = self.batch.min_obstacle_distance[0].item()
        if extra_info:
            info.update(extra_info)
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self.render_mode == "human":  # one frame per call, paced at render_fps
            if self._viewer is None:  # rcc_gym.teleop.viewer's PacedViewer (register_viewer)
                self._viewer = VIEWERS["human"](self.model, self.data, self.metadata["render_fps"])
            self._viewer.sync()
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            self._camera = scene_camera(self.model)
        mujoco.mj_camlight(self.model, self.data)  # cameras and lights: not part of mj_kinematics
        self._renderer.update_scene(self.data, camera=self._camera)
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
        state.pop("_camera", None)  # made again with the renderer
        return state

    # -- actions ------------------------------------------------------------------------

    def check_action(self, action: Any) -> np.ndarray:
        """Validated copy of ``action`` (float64, clipped to [-1, 1]); raises InvalidActionError."""
        return self.batch.check_actions(action, self._action_shape)

    def joint_velocity_request(self, action: np.ndarray) -> FloatArray:
        """Joint velocity [rad/s] asked by a joint-velocity action in [-1, 1] (broadcasts over (..., n))."""
        return self.batch.joint_velocity_request(action)

    def ee_velocity_request(self, action: np.ndarray) -> FloatArray:
        """End-effector velocity [m/s] asked by an operational action in [-1, 1]."""
        return self.batch.ee_velocity_request(action)

    def hybrid_request(self, action: np.ndarray, jacobian: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(ẋ + J·v_q, v_q)`` of a hybrid action (..., m + n) (see :meth:`ArmBatch.hybrid_request`)."""
        return self.batch.hybrid_request(action, jacobian)

    def raw_command(self, action: np.ndarray, jacobian: FloatArray | None = None) -> FloatArray:
        """The unconstrained command of the raw arm for validated actions [rad/s] (broadcasts over (..., a)).

        ``jacobian`` (..., m, n): the end-effector Jacobian, this env's at its state by default.
        """
        return self.batch.raw_command(action, self.batch.ee_jacobian[0] if jacobian is None else jacobian)

    # -- state -------------------------------------------------------------------------

    def obstacle_pairs(self) -> Obstacles | None:
        """The link/obstacle pairs at the current state, unbatched (``None`` without obstacles)."""
        if not self.batch.num_pairs:
            return None
        return self.kinematics.obstacle_pairs(self.data)

    def set_state(self, q: FloatArray, v: FloatArray | None = None) -> None:
        """Set joint positions [rad] and the current velocity [rad/s] from outside.

        The state may break the limits (to test recovery); it must be finite.
        """
        b = self.batch
        q = b.check_vector("q", q, (self.n,), state=True)
        v = np.zeros(self.n) if v is None else b.check_vector("v", v, (self.n,), state=True)
        b.set_state(q[None], v[None])

    def set_target(self, target: FloatArray) -> None:
        """Move the target [m] (task coordinates)."""
        self.batch.target[0] = self.batch.check_vector("target", target, (self.m,), state=True)
        self.batch.target_configuration[0] = np.nan
        self._show_target()

    def free_configuration(self, rng: np.random.Generator) -> FloatArray:
        """A configuration [rad] uniform in the inner ranges and ``clearance`` from obstacles, drawn from ``rng``."""
        return self.batch.free_configuration(rng)

    # -- helpers ------------------------------------------------------------------------

    def _observation(self) -> np.ndarray | dict[str, np.ndarray]:
        return row_observation(self.batch.observations(), 0)

    def _info(self, costs: FloatArray, distance: float | None = None) -> dict[str, Any]:
        if distance is None:
            distance = float(self.batch.distances()[0])
        return self._info_of([distance, *costs.tolist(), *self.batch.totals[0].tolist()])

    def _info_of(self, record: list[float]) -> dict[str, Any]:
        """The info of ``record``: the distance [m], the four costs, the four running totals (Python floats)."""
        distance, c0, c1, c2, c3, t0, t1, t2, t3 = record
        return {  # one literal: the keys of COST_KINDS, in order
            "distance": distance,
            "is_success": distance < self.success_radius,
            "cost": c0 + c1 + c2 + c3,
            "cost_position": c0,
            "cost_velocity": c1,
            "cost_acceleration": c2,
            "cost_collision": c3,
            "episode_cost": t0 + t1 + t2 + t3,
            "episode_cost_position": t0,
            "episode_cost_velocity": t1,
            "episode_cost_acceleration": t2,
            "episode_cost_collision": t3,
        }

    def _show_target(self) -> None:
        if self._target_mocap >= 0:  # (without a marker, self.data is already at q)
            pose_scene(self.kinematics, self.data, self._target_mocap, self.batch.qpos[0], self.batch.target[0])


def row_observation(obs: np.ndarray | dict[str, np.ndarray], i: int) -> np.ndarray | dict[str, np.ndarray]:
    """Row ``i`` of batched observations: of the array, or of each entry of a goal observation's dict."""
    if isinstance(obs, dict):
        return {key: value[i] for key, value in obs.items()}
    return obs[i]


def scene_camera(model: mujoco.MjModel) -> str | mujoco.MjvCamera:
    """The camera frames are rendered from: the model's ``overview`` camera, else a free one framing the model."""
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "overview") >= 0:
        return "overview"
    camera = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, camera)  # looks at the model's centre from its extent
    return camera


def target_mocap(model: mujoco.MjModel) -> int:
    """The mocap index of the model's ``target`` marker body, or -1 when it has none."""
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "target") < 0:
        return -1
    return int(model.body("target").mocapid[0])


def pose_scene(kinematics: ArmKinematics, data: mujoco.MjData, mocap: int, q: FloatArray, target: FloatArray) -> None:
    """Put the arm at ``q`` [rad] and the target marker (mocap ``mocap``, -1 for none) at ``target`` [m] in ``data``."""
    if mocap >= 0:
        data.mocap_pos[mocap] = 0.0
        data.mocap_pos[mocap, kinematics.task_axes] = target
    kinematics.update(data, q)  # a mocap pose reaches xpos (rendering) via mj_kinematics


def register_viewer(render_mode: str, factory: Callable[..., Any]) -> None:
    """Make ``render_mode`` (``"human"``) show the env in ``factory(model, data, fps)``: ``sync()``, ``close()``.

    :mod:`rcc_gym.teleop.viewer` registers its ``PacedViewer`` for ``"human"`` when it is imported, which
    ``import rcc_gym`` arranges before the first frame (:mod:`rcc_gym.registry`).
    """
    VIEWERS.register(render_mode, factory)

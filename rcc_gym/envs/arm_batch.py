r"""The reaching task of ``N`` arms, written once for one env and for a batch.

:class:`ArmBatch` holds everything both :class:`~rcc_gym.envs.reach.ArmReachEnv`
(a batch of one behind ``gym.Env``) and
:class:`~rcc_gym.envs.vector.ArmReachVectorEnv` (``N`` rows behind
``VectorEnv``) compute: the validated settings, the state ``(q, v)`` and the
target of every row, the action checks and the requests an action makes, the
execution of a joint command (27), the four costs, the reward, the
observation and the start sampling. Its kinematics are a
:class:`~rcc_gym.robots.kinematics.BatchKinematics`.

Shapes: ``q``, ``v``, ``target_configuration`` (N, n); ``target`` (N, m);
actions (N, a); costs (N, 4) in the order of :data:`COST_KINDS`.

Two dynamics (``dynamics``): ``"kinematic"`` (default), the paper's ideal arm
that executes each command exactly (27); ``"servo"``, the arm stepped by MuJoCo
physics behind a joint-velocity servo (:class:`~rcc_gym.robots.servo.ServoArm`).
Then the *measured* state ``qpos``, ``qvel`` (what the costs, the reward and
the observation are made of) and the state the filters are given, ``q``, ``v``
(the servo's flat output and the last command, :mod:`rcc_gym.control.servo`),
are two things; in the kinematic mode they are the same arrays.
"""

from __future__ import annotations

import numbers
from typing import Any, Literal

import mujoco
import numba as nb
import numpy as np
from gymnasium import logger as gym_logger
from gymnasium import spaces as gym_spaces

from rcc_gym.control.ivk import weighted_solve
from rcc_gym.control.jerk import jerk_limit_vector
from rcc_gym.control.limits import FloatArray, JointLimits
from rcc_gym.control.servo import flat_output, lag_clearance_loss, model_error_margins, predicted_state, shrunk_limits
from rcc_gym.errors import InvalidActionError, InvalidConfigError, InvalidStateError
from rcc_gym.robots.kinematics import ArmKinematics, BatchKinematics
from rcc_gym.robots.servo import ARMATURE, TORQUE_LIMIT, ServoArm, ServoKind
from rcc_gym.robots.specs import RobotSpec

ActionType = Literal["operational", "joint_velocity", "hybrid"]
ACTION_TYPES: tuple[ActionType, ...] = ("operational", "joint_velocity", "hybrid")

ObservationType = Literal["flat", "goal"]
OBSERVATION_TYPES: tuple[ObservationType, ...] = ("flat", "goal")
"""``"flat"``: one Box ``[q, v, x, x*, x* - x]``; ``"goal"``: Gymnasium-Robotics' ``Dict`` (:meth:`ArmBatch.spaces`)."""

RewardType = Literal["dense", "sparse"]
REWARD_TYPES: tuple[RewardType, ...] = ("dense", "sparse")
"""``"dense"``: ``-distance`` (and a success bonus); ``"sparse"``: ``-1`` outside ``success_radius``, ``0`` inside."""

COST_KINDS = ("position", "velocity", "acceleration", "collision")

Dynamics = Literal["kinematic", "servo"]
DYNAMICS: tuple[Dynamics, ...] = ("kinematic", "servo")
FilterState = Literal["flat_output", "measured"]
FILTER_STATES: tuple[FilterState, ...] = ("flat_output", "measured")
"""The state a filter is given on a servo-driven arm: the servo's flat output, or the measured positions."""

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

RAW_DAMPING = 1e-3
"""Damping ``λ`` [m] of the raw arm's pseudo-inverse ``Jᵀ(JJᵀ + λ²I)⁻¹``."""


def _kept(name: str, doc: str) -> property:
    """A state array the batch keeps for its life, updated in place: reading gives it, assigning copies into it."""

    def get(self: ArmBatch) -> FloatArray:
        return getattr(self, name)

    def put(self: ArmBatch, value: FloatArray) -> None:
        getattr(self, name)[:] = value

    return property(get, put, doc=f"{doc} The batch's own array, updated in place; assigning copies into it.")


class _StepRecord:
    """The kept outputs of :meth:`ArmBatch.execute_one`: the distance and the costs in one buffer, the reward."""

    def __init__(self, kinds: int) -> None:
        self.values = np.zeros(1 + kinds)  # [distance, costs...]
        self.reward = np.zeros(1)
        self._views()

    def _views(self) -> None:
        self.distance, self.costs = self.values[:1], self.values[1:].reshape(1, -1)

    def __getstate__(self) -> dict:
        return {"values": self.values, "reward": self.reward}  # views pickle as copies: made again

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views()


class ArmBatch:
    r"""``N`` rows of one arm-reaching task (see the module docstring).

    Args:
        robot: the arm (:mod:`rcc_gym.robots.specs`).
        num_rows: ``N >= 1``.
        action_type: ``"operational"``, ``"joint_velocity"`` or ``"hybrid"``.
        dt: control period [s], in (0, 1].
        ee_speed: end-effector speed [m/s] of a unit operational action; the robot's by default.
        reward_type: ``"dense"`` (``-distance_weight·distance + success_bonus·[success]``)
            or ``"sparse"`` (Gymnasium-Robotics' ``-1`` on every step that ends
            outside ``success_radius``, ``0`` inside; it takes neither weight nor bonus).
        distance_weight: reward weight of the distance to the target [1/m] (dense reward).
        success_bonus: reward added on every step that ends within ``success_radius`` (dense reward).
        joint_shaping: reward weight [1/rad] of the progress toward the target's configuration.
        success_radius: distance [m] below which a step is a success.
        start_margin: fraction of each joint range kept free at reset, in [0, 0.5).
        clearance: distance [m] from obstacles of the start and target configurations.
        terminate_on_collision: a collision ends the episode.
        observation_type: ``"flat"`` or ``"goal"`` (:data:`OBSERVATION_TYPES`, :meth:`spaces`).
        start_keyframe: a keyframe of the model (its name, or its index) whose
            arm configuration starts every episode, at rest; ``None`` (default):
            a random start (:meth:`free_configuration`).
        dynamics: ``"kinematic"`` (default: (27), exact) or ``"servo"`` (MuJoCo
            physics behind a joint-velocity servo, :class:`~rcc_gym.robots.servo.ServoArm`).
        servo: with ``"servo"``: ``"computed_torque"`` (default, the ideal
            first-order servo) or ``"pd"`` (a decentralised velocity servo
            with gravity compensation).
        servo_bandwidth: the servo's bandwidth [Hz] (``τ = 1/(2π·bandwidth)``).
        physics_dt: the physics step [s]; it divides ``dt``.
        latency: 0 or 1: a command is applied that many periods after it is computed.
        filter_state: ``"flat_output"`` (default): the filters are given the
            servo's flat output ``q + (τ − h)·q̇`` (predicted one period on
            with ``latency=1``) and their own last command; ``"measured"``:
            the measured positions instead (an ablation: it breaks the guarantee).
        servo_armature: armature of every joint [kg·m²] (the reflected rotor
            inertia: large for a highly geared arm).
        servo_torque_limit: torque limit of every joint [N·m].
        jerk_limits: the joints' jerk limits [rad/s³], a positive number or n of them:
            the filters then keep them too (:mod:`rcc_gym.control.jerk`), and
            :attr:`jerk_excess` reports the executed commands' jerk; ``None``
            (default): the robot's (``RobotSpec.jerk_limits``, if it has any);
            ``False``: none.
        servo_margins: the margins of a servo's model error (``"pd"``):
            ``None`` (default) applies the derived ones where the derivation
            exists (:meth:`~rcc_gym.robots.servo.ServoArm.model_error_bound`) and
            warns where it does not; ``True`` requires them; ``False`` applies none.
    """

    def __init__(
        self,
        robot: RobotSpec,
        num_rows: int = 1,
        *,
        action_type: ActionType = "operational",
        dt: float = 0.01,
        ee_speed: float | None = None,
        reward_type: RewardType = "dense",
        distance_weight: float = 1.0,
        success_bonus: float = 0.0,
        joint_shaping: float = 0.0,
        success_radius: float = 0.02,
        start_margin: float = 0.1,
        clearance: float = 0.05,
        terminate_on_collision: bool = False,
        observation_type: ObservationType = "flat",
        start_keyframe: int | str | None = None,
        dynamics: Dynamics = "kinematic",
        servo: ServoKind = "computed_torque",
        servo_bandwidth: float = 20.0,
        physics_dt: float = 0.001,
        latency: int = 0,
        filter_state: FilterState = "flat_output",
        servo_armature: float = ARMATURE,
        servo_torque_limit: float = TORQUE_LIMIT,
        servo_margins: bool | None = None,
        jerk_limits: Any = None,
    ) -> None:
        if observation_type not in OBSERVATION_TYPES:
            raise InvalidConfigError(f"observation_type must be one of {OBSERVATION_TYPES}, got {observation_type!r}")
        if observation_type == "goal" and joint_shaping:
            raise InvalidConfigError(
                "joint_shaping must be 0 with observation_type='goal': its reward term follows the configuration "
                "the target was drawn from, which a relabelled goal does not have (compute_reward could not be exact)"
            )
        if reward_type not in REWARD_TYPES:
            raise InvalidConfigError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
        if reward_type == "sparse" and (distance_weight != 1.0 or success_bonus != 0.0 or joint_shaping != 0.0):
            raise InvalidConfigError(
                "reward_type='sparse' is -1 outside success_radius and 0 inside: distance_weight, success_bonus "
                f"and joint_shaping belong to the dense reward, got {distance_weight!r}, {success_bonus!r}, "
                f"{joint_shaping!r}"
            )
        if action_type not in ACTION_TYPES:
            raise InvalidConfigError(f"action_type must be one of {ACTION_TYPES}, got {action_type!r}")
        if not (isinstance(dt, numbers.Real) and not isinstance(dt, bool) and np.isfinite(dt) and 0.0 < dt <= 1.0):
            raise InvalidConfigError(f"dt must be a number in (0, 1] s, got {dt!r}")
        if not 0.0 <= start_margin < 0.5:
            raise InvalidConfigError(f"start_margin must be in [0, 0.5), got {start_margin!r}")
        self.robot = robot
        self.action_type: ActionType = action_type
        self.dt = float(dt)
        self.ee_speed = float(robot.ee_speed if ee_speed is None else ee_speed)
        if not self.ee_speed > 0.0:
            raise InvalidConfigError(f"ee_speed must be > 0 m/s, got {ee_speed!r}")
        self.reward_type: RewardType = reward_type
        sparse = reward_type == "sparse"
        self.distance_weight = 0.0 if sparse else float(distance_weight)
        self.success_bonus = 1.0 if sparse else _finite("success_bonus", success_bonus)
        self.reward_offset = -1.0 if sparse else 0.0
        """Added to every step's reward: -1 for the sparse reward (then 0 or -1), else 0."""
        self.joint_shaping = _finite("joint_shaping", joint_shaping)
        self.success_radius = float(success_radius)
        self.start_margin = float(start_margin)
        self.clearance = float(clearance)
        self.terminate_on_collision = bool(terminate_on_collision)
        self.observation_type: ObservationType = observation_type

        try:
            self.model = mujoco.MjModel.from_xml_path(robot.model_path)
        except (ValueError, OSError) as exc:
            raise InvalidConfigError(f"model_path: cannot load {robot.model_path!r}: {exc}") from exc
        self.kinematics = ArmKinematics(
            self.model, robot.ee_site, robot.task_axes, robot.obstacle_geoms, arm_joints=robot.arm_joints
        )
        self.limits: JointLimits = self.kinematics.joint_limits(robot.velocity_limits, robot.acceleration_limits)
        self.n, self.m = self.limits.n, len(robot.task_axes)
        self.start_keyframe = start_keyframe
        self.start_configuration = keyframe_configuration(self.model, start_keyframe, self.limits)
        """The arm part [rad] of ``start_keyframe``, (n,), or ``None`` (random starts)."""
        self.num_rows = int(num_rows)
        self.action_dim = {"operational": self.m, "joint_velocity": self.n, "hybrid": self.m + self.n}[action_type]
        self.obs_bound = np.concatenate(
            [np.full(self.n, OBS_BOUNDS[0]), np.full(self.n, OBS_BOUNDS[1]), np.full(3 * self.m, OBS_BOUNDS[2])]
        ).astype(np.float32)
        self._sample_data = mujoco.MjData(self.model)  # scratch for start/target sampling
        self.batch_kinematics = BatchKinematics(
            self.kinematics, self.num_rows, jacobian=action_type != "joint_velocity", pair_geometry=False
        )
        self.num_pairs = len(self.kinematics.pairs)

        big_n, n = self.num_rows, self.n
        self._q, self._v, self._target = np.zeros((big_n, n)), np.zeros((big_n, n)), np.zeros((big_n, self.m))
        self.target_configuration = np.full((big_n, n), np.nan)
        """The configuration [rad] each row's target was drawn from; NaN rows for targets given from outside."""
        self.totals = np.zeros((big_n, len(COST_KINDS)))
        """Running episode totals of the costs, (N, 4)."""
        # The limits as one (2, 3, n) array: [lower, upper] x [position, velocity, acceleration].
        lim = self.limits
        self._bounds = np.array([[lim.q_min, lim.v_min, lim.a_min], [lim.q_max, lim.v_max, lim.a_max]])
        tol = VIOLATION_TOLERANCE
        self._slack = np.array([tol["position"], tol["velocity"], tol["acceleration"]])
        self._all = range(big_n)
        self._everyone = np.ones(big_n, dtype=np.bool_)
        self._reward_settings = np.array(
            [
                VIOLATION_TOLERANCE["collision"],
                self.distance_weight,
                self.success_bonus,
                self.success_radius,
                self.reward_offset,
            ]
        )
        self.min_obstacle_distance = np.full(big_n, np.inf)
        """Each row's smallest link/obstacle distance [m] after the last step, (N,) (inf without obstacles)."""
        self._record = _StepRecord(len(COST_KINDS))
        self._dynamics(
            dynamics, servo, servo_bandwidth, physics_dt, latency, filter_state, servo_armature, servo_torque_limit,
            servo_margins,
        )  # fmt: skip
        self._a = np.zeros((big_n, n))
        jerk = getattr(robot, "jerk_limits", None) if jerk_limits is None else jerk_limits
        self.jerk_limits = None if jerk is None or jerk is False else jerk_limit_vector(jerk, n)
        """The jerk limits [rad/s³], (n,), or ``None``: see ``jerk_limits``."""
        self.jerk_excess = np.zeros(big_n)
        """Each row's largest jerk of the last step's command beyond :attr:`jerk_limits` [rad/s³], (N,)."""
        self.refresh()

    def _dynamics(
        self,
        dynamics: Dynamics,
        servo: ServoKind,
        bandwidth: float,
        physics_dt: float,
        latency: int,
        filter_state: FilterState,
        armature: float,
        torque_limit: float,
        margins: bool | None,
    ) -> None:
        """The measured state and, with ``dynamics="servo"``, the physics behind it and the filters' limits."""
        if dynamics not in DYNAMICS:
            raise InvalidConfigError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
        if filter_state not in FILTER_STATES:
            raise InvalidConfigError(f"filter_state must be one of {FILTER_STATES}, got {filter_state!r}")
        if latency not in (0, 1) or isinstance(latency, bool):
            raise InvalidConfigError(f"latency must be 0 or 1 (periods), got {latency!r}")
        self.dynamics: Dynamics = dynamics
        big_n, n = self.num_rows, self.n
        self.step_excess = np.zeros((big_n, 3))
        """Each row's largest excess over the last step of the measured position [rad] and velocity [rad/s]
        (at every physics step) and 10 ms acceleration [rad/s²], (N, 3); 0 where within (servo only)."""
        self.torque_saturation = np.zeros(big_n, dtype=np.int64)
        """Physics steps of the last period whose torque was clipped, per row (servo only)."""
        self.filter_limits = self.limits
        """The limits the filters are given: :attr:`limits`, shrunk by the servo's model-error margins if any."""
        self.model_error = 0.0
        """The servo's model-error bound ``ε`` [rad/s] behind :attr:`filter_limits` (0: exact, or none applied)."""
        if dynamics == "kinematic":
            self.servo_arm: ServoArm | None = None
            self.qpos, self.qvel = self._q, self._v  # measured = executed
            self.measured_kinematics = self.batch_kinematics
            self.latency, self.state_lag, self.clearance_loss = 0, 0.0, 0.0
            self.servo, self.servo_bandwidth, self.physics_dt = servo, bandwidth, physics_dt
            self.filter_state = filter_state
            return
        self.servo_arm = ServoArm(
            self.robot.model_path, n, (self.limits.q_min, self.limits.q_max), self.dt, servo=servo,
            bandwidth=bandwidth, physics_dt=physics_dt, armature=armature, torque_limit=torque_limit,
        )  # fmt: skip
        self.servo, self.servo_bandwidth, self.physics_dt = servo, float(bandwidth), float(physics_dt)
        self.latency, self.filter_state = int(latency), filter_state
        self.state_lag = self.servo_arm.flat_gain if filter_state == "flat_output" else 0.0
        """``τ − h`` [s]: the filters' state is ``qpos + state_lag·qvel`` (0 with ``filter_state="measured"``)."""
        self.clearance_loss = (
            lag_clearance_loss(self.kinematics.reach, self.limits, self.servo_arm.tau, self.servo_arm.flat_gain)
            if self.num_pairs
            else 0.0
        )
        """How much closer [m] the measured links may come to an obstacle than the filter's state
        (:func:`~rcc_gym.control.servo.lag_clearance_loss`); the filters' envelope is raised by it."""
        self.qpos, self.qvel = np.zeros((big_n, n)), np.zeros((big_n, n))
        self.measured_kinematics = BatchKinematics(self.kinematics, big_n, jacobian=False, pair_geometry=False)
        if servo == "pd" and margins is not False:
            self._model_error_margins(required=margins is True)

    def _model_error_margins(self, required: bool) -> None:
        """The decentralised servo's derived margins into :attr:`filter_limits` (or a warning where none exist)."""
        lim = self.limits
        bound = self.servo_arm.model_error_bound(np.maximum(lim.v_max, -lim.v_min), np.maximum(lim.a_max, -lim.a_min))
        epsilon = bound["epsilon"]
        try:
            if not np.isfinite(epsilon):
                raise InvalidConfigError(
                    f"servo='pd': no derived bound on the servo's model error exists for this arm (the coupling "
                    f"sup‖M⁻¹D − I‖∞ = {bound['e_M']:.2f} is not below 1; a larger servo_armature makes it smaller)"
                )
            self.filter_limits = shrunk_limits(lim, model_error_margins(lim, epsilon, self.dt))
            self.model_error = epsilon
        except InvalidConfigError as exc:
            if required:
                raise InvalidConfigError(f"servo_margins=True: {exc}") from None
            gym_logger.warn(f"{exc}; the filter runs without margins and the limits are not guaranteed")

    # -- the state: arrays kept for the batch's life, which the filters bind to ----------------------

    q = _kept("_q", "Joint positions [rad], (N, n).")
    v = _kept("_v", "Joint velocities, the last commands [rad/s], (N, n).")
    a = _kept("_a", "The last commands' accelerations ``(v(k-1) − v(k-2))/dt`` [rad/s²], (N, n) (with jerk limits).")
    target = _kept("_target", "Targets [m], (N, m).")

    def spaces(self) -> tuple[gym_spaces.Box, gym_spaces.Box | gym_spaces.Dict]:
        r"""The action space (float32 in [-1, 1]) and observation space of one row.

        ``observation_type="flat"``: ``Box(-b, b, (2n + 3m,), float32)``,
        ``[q, v, x, x*, x* - x]``. ``"goal"``: the ``Dict`` of
        Gymnasium-Robotics, ``observation`` ``[q, v]`` (float32, (2n,)),
        ``achieved_goal`` ``x`` and ``desired_goal`` ``x*`` (float64 [m],
        (m,), within ``±OBS_BOUNDS[2]``): the goals are the very numbers the
        reward was computed from, so that :meth:`compute_reward` gives it back
        exactly. ``observation`` holds nothing of the target, which HER
        relabels in ``desired_goal`` only.
        """
        action = gym_spaces.Box(-1.0, 1.0, (self.action_dim,), np.float32)
        if self.observation_type == "flat":
            return action, gym_spaces.Box(-self.obs_bound, self.obs_bound, dtype=np.float32)
        state = self.obs_bound[: 2 * self.n]
        goal = gym_spaces.Box(-OBS_BOUNDS[2], OBS_BOUNDS[2], (self.m,), np.float64)
        observation = gym_spaces.Box(-state, state, dtype=np.float32)
        return action, gym_spaces.Dict(
            {"observation": observation, "achieved_goal": goal, "desired_goal": goal}  # the Dict sorts the keys
        )

    # -- kinematics ------------------------------------------------------------------------

    def require_pair_geometry(self) -> None:
        """Compute, from now on, what the obstacle rows of a filter need (closest-point Jacobians, normals)."""
        if self.batch_kinematics.enable_pair_geometry():
            self.refresh()

    def refresh(self, rows: np.ndarray | range | None = None) -> None:
        """Recompute the kinematics of the given rows (all by default) at their ``q`` (and measured ``qpos``)."""
        self.batch_kinematics.refresh(self._q, rows)
        if self.servo_arm is not None:
            self.measured_kinematics.refresh(self.qpos, rows)

    @property
    def ee_position(self) -> FloatArray:
        """End-effector task coordinates [m] of every row, (N, m) (a view, refreshed in place)."""
        return self.batch_kinematics.ee_position

    @property
    def measured_ee_position(self) -> FloatArray:
        """End-effector task coordinates [m] of every row at its measured ``qpos``, (N, m) (a view)."""
        return self.measured_kinematics.ee_position

    @property
    def ee_jacobian(self) -> FloatArray:
        """Task Jacobians [m/rad] of every row, (N, m, n) (a view, refreshed in place)."""
        return self.batch_kinematics.ee_jacobian

    def distances(self) -> FloatArray:
        """Distance [m] from each row's end effector to its target, (N,)."""
        out = np.empty(self.num_rows)
        _distance_and_collision(
            self.measured_kinematics.ee_position, self._target, _NO_PAIRS, 0.0, self._everyone, out, None
        )
        return out

    # -- actions ---------------------------------------------------------------------------

    def check_actions(self, actions: Any, shape: tuple[int, ...], name: str = "action") -> FloatArray:
        """Validated float64 copy of ``actions`` of ``shape``, clipped to [-1, 1]; else InvalidActionError."""
        arr = np.asarray(actions)
        if arr.dtype.kind not in "fiu":
            raise InvalidActionError(f"{name} must be a real-valued array, got dtype {arr.dtype}")
        if arr.shape != shape:
            raise InvalidActionError(f"{name} must have shape {shape} ({self.action_type}), got {arr.shape}")
        arr = arr.astype(np.float64, order="C")  # a copy: the caller's array is never edited
        if not _clip_unit_if_finite(arr):
            if arr.ndim == 2:
                bad = np.flatnonzero(~np.isfinite(arr).all(axis=-1)).tolist()
                raise InvalidActionError(f"{name} must be finite; rows {bad} are not")
            raise InvalidActionError(f"{name} must be finite, got {arr}")
        return arr

    def joint_velocity_request(self, action: FloatArray) -> FloatArray:
        """Joint velocity [rad/s] asked by a joint-velocity action in [-1, 1] (broadcasts over (..., n))."""
        return np.where(action > 0.0, action * self.limits.v_max, -action * self.limits.v_min)

    def ee_velocity_request(self, action: FloatArray) -> FloatArray:
        """End-effector velocity [m/s] asked by an operational action in [-1, 1]."""
        return action * self.ee_speed

    def hybrid_request(self, action: FloatArray, jacobian: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(ẋ + J·v_q, v_q)`` of a hybrid action (..., m + n), broadcasting.

        The end-effector velocity [m/s] that the command ``v_q + J⁺ẋ`` makes,
        the joint part's own motion included, and the joint part [rad/s].
        """
        v_q = self.joint_velocity_request(action[..., self.m :])
        return self.ee_velocity_request(action[..., : self.m]) + (jacobian @ v_q[..., None])[..., 0], v_q

    def raw_command(self, action: FloatArray, jacobian: FloatArray | None = None) -> FloatArray:
        """The unconstrained command [rad/s] of the raw arm for validated actions (..., a).

        ``jacobian`` (..., m, n): the end-effector Jacobian, the rows' own by default.
        """
        if self.action_type == "joint_velocity":
            return self.joint_velocity_request(action)
        if jacobian is None:
            jacobian = self.ee_jacobian
        if self.action_type == "hybrid":
            ee, joints = action[..., : self.m], action[..., self.m :]
            return raw_operational_command(jacobian, self.ee_velocity_request(ee)) + self.joint_velocity_request(joints)
        return raw_operational_command(jacobian, self.ee_velocity_request(action))

    # -- one step ----------------------------------------------------------------------------

    def execute(
        self, command: FloatArray, rows: np.ndarray | None = None
    ) -> tuple[FloatArray, FloatArray, np.ndarray, FloatArray]:
        """Execute the joint commands ``command`` (N, n) [rad/s] for one period (27) and account for them.

        ``rows``: a bool mask (N,) of the rows that step (all by default); the
        others keep their state and get zero costs and rewards. Returns
        ``(costs (N, 4), rewards (N,), terminated (N,), distance (N,))``, the
        last the distance [m] from each end effector to its target after the
        step; the costs are those of the executed motion, checked against the
        limits with :data:`VIOLATION_TOLERANCE`, and are added to :attr:`totals`.
        """
        everyone = rows is None or bool(rows.all())
        costs = np.zeros((self.num_rows, len(COST_KINDS)))
        distance, reward = np.empty((2, self.num_rows))
        stepping, refreshed = (self._everyone, self._all) if everyone else (rows, np.flatnonzero(rows))
        progress = self._step(command, stepping, refreshed, costs, distance, reward)
        if progress is not None:
            reward += self.joint_shaping * np.where(stepping, np.nan_to_num(progress), 0.0)
        terminated = costs[:, 3] > 0.0 if self.terminate_on_collision else np.zeros(self.num_rows, dtype=bool)
        return costs, reward, terminated, distance

    def execute_one(self, command: FloatArray) -> tuple[list[float], float, bool]:
        """:meth:`execute` of a batch of one, command (n,) [rad/s], without the batch bookkeeping.

        Returns ``(record, reward, terminated)``: ``record`` the distance [m]
        to the target after the step, the four costs, then the four running
        totals, as Python floats; the outputs are buffers kept between calls.
        """
        rec = self._record
        progress = self._step(command[None], self._everyone, self._all, rec.costs, rec.distance, rec.reward)
        reward = rec.reward[0]
        if progress is not None:
            reward += self.joint_shaping * float(np.nan_to_num(progress[0]))
        terminated = self.terminate_on_collision and rec.costs[0, 3] > 0.0
        return rec.values.tolist() + self.totals[0].tolist(), float(reward), bool(terminated)

    def _step(
        self,
        command: FloatArray,
        stepping: np.ndarray,
        refreshed: np.ndarray | range,
        costs: FloatArray,
        distance: FloatArray,
        reward: FloatArray,
    ) -> FloatArray | None:
        """(27) on the stepping rows, the kinematics of the ``refreshed`` rows, the accounting into the outputs.

        Returns the shaping progress, if any (:meth:`_integrate`).
        """
        progress = self._integrate(command, stepping, costs)
        self.batch_kinematics.refresh(self._q, refreshed)
        kin = self.measured_kinematics
        if self.servo_arm is not None:
            kin.refresh(self.qpos, refreshed)
        _account(
            kin.ee_position, self._target, kin.distance, self._reward_settings, stepping, distance, costs, reward,
            self.totals, self.min_obstacle_distance,
        )  # fmt: skip
        return progress

    def _integrate(self, command: FloatArray, stepping: np.ndarray, costs: FloatArray) -> FloatArray | None:
        """(27) in place on the stepping rows, their costs 0-2 into ``costs``; the shaping progress, if any.

        A non-finite command on a stepping row raises InvalidActionError before anything changes.
        """
        if self.joint_shaping:  # the step's progress toward q*; NaN rows (targets given from outside) have none
            before = np.linalg.norm(self.qpos - self.target_configuration, axis=-1)
        if self.jerk_limits is not None:  # the command's acceleration, before v becomes the command
            acceleration = (command - self._v) / self.dt
        if self.servo_arm is None:
            ok = _integrate_and_check(self._q, self._v, command, self._bounds, self._slack, self.dt, stepping, costs)
        else:
            ok = self._servo_step(command, stepping, costs)
        if ok and self.jerk_limits is not None:
            jerk = np.abs(acceleration - self._a) / self.dt - self.jerk_limits
            self.jerk_excess[:] = np.where(stepping, np.maximum(jerk.max(axis=-1), 0.0), 0.0)
            self._a[stepping] = acceleration[stepping]
        if not ok:
            bad = np.flatnonzero(stepping & ~np.isfinite(command).all(axis=-1)).tolist()
            raise InvalidActionError(f"joint command must be finite; rows {bad} are not")
        if self.joint_shaping:
            return before - np.linalg.norm(self.qpos - self.target_configuration, axis=-1)
        return None

    def _servo_step(self, command: FloatArray, stepping: np.ndarray, costs: FloatArray) -> bool:
        """One period of physics on the stepping rows; the measured costs 0-2; the filters' state after it.

        With ``latency=1`` the command applied is the one sent the period
        before (``v``), and ``command`` goes in flight. The filters' state is
        then ``p + latency·command·dt`` (:func:`~rcc_gym.control.servo.predicted_state`)
        and ``v = command``. False, having changed nothing, if a stepping row's command is not finite.
        """
        # the physics refuses a non-finite command it applies; with latency the one sent now is checked here
        if self.latency and not np.isfinite(command[stepping]).all():
            return False
        applied = self._v if self.latency else command
        if not self.servo_arm.step(
            self.qpos, self.qvel, applied, stepping, self._bounds, self.step_excess, self.torque_saturation
        ):
            return False
        if stepping is not self._everyone:  # the rows that did not step: nothing happened to them
            self.step_excess[~stepping] = 0.0
            self.torque_saturation[~stepping] = 0
        costs[:, :3] = (self.step_excess > self._slack) & stepping[:, None]
        rows = slice(None) if stepping is self._everyone else stepping
        self._v[rows] = command[rows]
        self._q[rows] = self._servo_state(rows, command[rows])
        return True

    def _servo_state(self, rows: np.ndarray | slice, in_flight: FloatArray | float) -> FloatArray:
        """The filters' state of ``rows`` [rad]: the flat output, predicted past the command ``in_flight``."""
        p = flat_output(self.qpos[rows], self.qvel[rows], self.state_lag)
        return predicted_state(p, in_flight, self.dt, self.latency)

    def observations(self) -> np.ndarray | dict[str, np.ndarray]:
        """The observations of every row, clipped to the observation bounds (:meth:`spaces`).

        ``"flat"``: ``[q, v, x, x*, x* - x]``, float32 (N, 2n + 3m). ``"goal"``:
        a dict of ``observation`` (N, 2n) float32, ``achieved_goal`` and
        ``desired_goal`` (N, m) float64.
        """
        obs = np.empty((self.num_rows, self.obs_bound.size), dtype=np.float32)
        ee = self.measured_kinematics.ee_position
        _observe(self.qpos, self.qvel, ee, self._target, self.obs_bound, obs)
        if self.observation_type == "flat":
            return obs
        bound = OBS_BOUNDS[2]
        return {
            "observation": obs[:, : 2 * self.n].copy(),
            "achieved_goal": np.clip(ee, -bound, bound),
            "desired_goal": np.clip(self._target, -bound, bound),
        }

    def compute_reward(self, achieved_goal: Any, desired_goal: Any) -> FloatArray:
        r"""The reward of ending a step at ``achieved_goal`` when the goal is ``desired_goal``, (...,).

        ``-distance_weight·‖x* − x‖ + success_bonus·[‖x* − x‖ < success_radius]``
        plus ``reward_offset`` (the sparse reward is ``[success] − 1``), for goals
        of shape (..., m) [m], computed by the same code as the step's reward
        (:meth:`execute`), so equal to it bit for bit. It is the whole reward:
        the goal observation refuses ``joint_shaping``, the only term that
        depends on anything else.
        """
        achieved = np.asarray(achieved_goal, dtype=np.float64)
        desired = np.asarray(desired_goal, dtype=np.float64)
        if achieved.shape != desired.shape or achieved.ndim < 1 or achieved.shape[-1] != self.m:
            raise InvalidConfigError(
                f"achieved_goal and desired_goal must have the same shape (..., {self.m}), "
                f"got {achieved.shape} and {desired.shape}"
            )
        flat_achieved = np.ascontiguousarray(achieved.reshape(-1, self.m))
        flat_desired = np.ascontiguousarray(desired.reshape(-1, self.m))
        distance = np.empty(len(flat_achieved))
        everyone = np.ones(len(flat_achieved), dtype=np.bool_)
        _distance_and_collision(flat_achieved, flat_desired, _NO_PAIRS, 0.0, everyone, distance, None)
        reward = -self.distance_weight * distance + self.reward_offset
        if self.success_bonus != 0.0:
            reward = np.where(distance < self.success_radius, reward + self.success_bonus, reward)
        return reward.reshape(achieved.shape[:-1])

    # -- state -------------------------------------------------------------------------------

    def set_rows(
        self,
        rows: np.ndarray,
        q: FloatArray,
        target: FloatArray,
        target_configuration: FloatArray,
        v: FloatArray | None = None,
    ) -> None:
        """Start new episodes in ``rows`` (int indices): state, target, zero totals; kinematics refreshed."""
        self._put_state(rows, q, 0.0 if v is None else v)
        self._target[rows] = target
        self.target_configuration[rows] = target_configuration
        self.totals[rows] = 0.0
        self.refresh(rows)

    def set_state(self, q: FloatArray, v: FloatArray | None = None) -> None:
        """Set every row's joint positions (N, n) [rad] and velocities [rad/s] from outside (may break limits)."""
        q = self.check_vector("q", q, (self.num_rows, self.n), state=True)
        v = np.zeros_like(q) if v is None else self.check_vector("v", v, (self.num_rows, self.n), state=True)
        self._put_state(slice(None), q, v)
        self.refresh()

    def _put_state(self, rows: np.ndarray | slice, q: FloatArray, v: FloatArray | float) -> None:
        """Measured positions ``q`` and velocities ``v`` of ``rows``, moving steadily (``v`` the last command)."""
        self._v[rows] = v
        self._a[rows] = 0.0
        self.step_excess[rows], self.torque_saturation[rows], self.jerk_excess[rows] = 0.0, 0, 0.0
        if self.servo_arm is None:
            self._q[rows] = q
            return
        self.qpos[rows], self.qvel[rows] = q, v
        self._q[rows] = self._servo_state(rows, self.qvel[rows])  # moving steadily: v is the command in flight

    def start(self, rng: np.random.Generator) -> FloatArray:
        """An episode's start configuration [rad]: ``start_keyframe``'s if given, else drawn from ``rng``."""
        if self.start_configuration is not None:
            return self.start_configuration.copy()
        return self.free_configuration(rng)

    def draw_episode(self, rng: np.random.Generator) -> tuple[FloatArray, FloatArray, FloatArray]:
        """A start configuration, a target configuration and its end effector (the target), drawn from ``rng``."""
        q = self.start(rng)
        target_configuration = self.free_configuration(rng)
        return q, self.forward_one(target_configuration), target_configuration

    def forward_one(self, q: FloatArray) -> FloatArray:
        """End-effector task coordinates [m] of one configuration ``q`` (n,)."""
        self.kinematics.update(self._sample_data, q, jacobians=False)
        return self.kinematics.ee_position(self._sample_data).copy()

    def free_configuration(self, rng: np.random.Generator) -> FloatArray:
        """A configuration [rad] uniform in the inner ranges and ``clearance`` from obstacles, drawn from ``rng``."""
        lim = self.limits
        span = lim.q_max - lim.q_min
        lo, hi = lim.q_min + self.start_margin * span, lim.q_max - self.start_margin * span
        for _ in range(1000):
            q = rng.uniform(lo, hi)
            if not self.num_pairs:
                return q
            self.kinematics.update(self._sample_data, q)
            if self.kinematics.distances(self._sample_data).min() > self.clearance:
                return q
        raise InvalidConfigError("no configuration clear of the obstacles found in 1000 draws")

    def check_start(self, name: str, value: Any) -> FloatArray:
        """A start configuration [rad] (n,): finite and within the joint ranges, else InvalidStateError.

        (``set_state`` may put the arm outside its ranges, to test recovery; a reset may not.)
        """
        q = self.check_vector(name, value, (self.n,), state=True)
        lim = self.limits
        bad = np.flatnonzero((q < lim.q_min - 1e-12) | (q > lim.q_max + 1e-12))
        if bad.size:
            i = int(bad[0])
            raise InvalidStateError(
                f"{name} must be within the joint ranges; joint {i} has {q[i]:.6g} rad outside "
                f"[{lim.q_min[i]:.6g}, {lim.q_max[i]:.6g}] (set_state can start outside, to test recovery)"
            )
        return q

    @staticmethod
    def check_vector(name: str, value: Any, shape: tuple[int, ...], state: bool = False) -> FloatArray:
        """``value`` as a finite float64 array of ``shape``, else InvalidStateError or InvalidConfigError."""
        error = InvalidStateError if state else InvalidConfigError
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise error(f"{name} must be an array of numbers of shape {shape}, got {value!r}") from exc
        if arr.shape != shape or not np.isfinite(arr).all():
            raise error(f"{name} must be a finite array of shape {shape}, got {value!r}")
        return arr


@nb.njit(cache=True, nogil=True)
def _integrate_and_check(
    q: np.ndarray,
    v: np.ndarray,
    command: np.ndarray,
    bounds: np.ndarray,
    slack: np.ndarray,
    dt: float,
    stepping: np.ndarray,
    costs: np.ndarray,
) -> bool:  # pragma: no cover - compiled
    """The discrete model (27) in place, and the position, velocity and acceleration checks, row by row.

    For the rows in ``stepping``: ``q ← q + command·dt``, ``v ← command``, and
    ``costs[:, 0:3]`` = 1 where the new ``q``, ``command`` or ``(command -
    v)/dt`` leaves ``[bounds[0, k] - slack[k], bounds[1, k] + slack[k]]`` on
    some joint. The other rows are left as they are. Returns False, having
    changed nothing, if a stepping row's command is not finite.
    """
    for b in range(q.shape[0]):
        if stepping[b]:
            for i in range(q.shape[1]):
                if not np.isfinite(command[b, i]):
                    return False
    for b in range(q.shape[0]):
        if not stepping[b]:
            continue
        pos = vel = acc = 0.0
        for i in range(q.shape[1]):
            c = command[b, i]
            x = q[b, i] + c * dt
            a = (c - v[b, i]) / dt
            q[b, i] = x
            v[b, i] = c
            if x < bounds[0, 0, i] - slack[0] or x > bounds[1, 0, i] + slack[0]:
                pos = 1.0
            if c < bounds[0, 1, i] - slack[1] or c > bounds[1, 1, i] + slack[1]:
                vel = 1.0
            if a < bounds[0, 2, i] - slack[2] or a > bounds[1, 2, i] + slack[2]:
                acc = 1.0
        costs[b, 0], costs[b, 1], costs[b, 2] = pos, vel, acc
    return True


_NO_PAIRS = np.zeros((0, 0))


@nb.njit(cache=True, nogil=True)
def _clip_unit_if_finite(array: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Clip ``array`` (C-contiguous) to [-1, 1] in place and return True; False, untouched, if one is not finite."""
    x = array.reshape(-1)
    for i in range(x.size):
        if not np.isfinite(x[i]):
            return False
    for i in range(x.size):
        x[i] = min(max(x[i], -1.0), 1.0)
    return True


@nb.njit(cache=True, nogil=True)
def _observe(
    q: np.ndarray, v: np.ndarray, ee: np.ndarray, target: np.ndarray, bound: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Rows ``[q, v, x, x*, x* - x]`` into ``out`` (float32), each entry clipped to ``±bound``."""
    n, m = q.shape[1], ee.shape[1]
    for b in range(q.shape[0]):
        for i in range(n):
            out[b, i] = q[b, i]
            out[b, n + i] = v[b, i]
        for k in range(m):
            out[b, 2 * n + k] = ee[b, k]
            out[b, 2 * n + m + k] = target[b, k]
            out[b, 2 * n + 2 * m + k] = target[b, k] - ee[b, k]
        for i in range(out.shape[1]):
            out[b, i] = min(max(out[b, i], -bound[i]), bound[i])


@nb.njit(cache=True, nogil=True)
def _distance_and_collision(
    ee: np.ndarray,
    target: np.ndarray,
    pair_distance: np.ndarray,
    tol: float,
    stepping: np.ndarray,
    distance: np.ndarray,
    costs: np.ndarray | None,
    min_distance: np.ndarray | None = None,
) -> None:  # pragma: no cover - compiled
    """``distance[b] = ‖target_b - ee_b‖`` [m]; ``costs[b, 3]`` = 1 where a stepping row has a pair below ``-tol``.

    ``min_distance`` (N,), when given: each row's smallest pair distance [m].
    """
    for b in range(ee.shape[0]):
        s = 0.0
        for k in range(ee.shape[1]):
            e = target[b, k] - ee[b, k]
            s += e * e
        distance[b] = np.sqrt(s)
        if pair_distance.shape[0]:
            low = np.inf
            for k in range(pair_distance.shape[1]):
                low = min(low, pair_distance[b, k])
            if costs is not None and stepping[b]:
                costs[b, 3] = 1.0 if low < -tol else 0.0
            if min_distance is not None:
                min_distance[b] = low


@nb.njit(cache=True, nogil=True)
def _reward_and_totals(
    distance: np.ndarray,
    costs: np.ndarray,
    stepping: np.ndarray,
    weight: float,
    bonus: float,
    radius: float,
    offset: float,
    reward: np.ndarray,
    totals: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``reward = -weight·distance + offset + bonus·[distance < radius]`` on stepping rows, else 0; totals += costs."""
    for b in range(distance.shape[0]):
        if stepping[b]:
            r = -weight * distance[b] + offset
            if bonus != 0.0 and distance[b] < radius:
                r += bonus
            reward[b] = r
        else:
            reward[b] = 0.0
        for k in range(costs.shape[1]):
            totals[b, k] += costs[b, k]


@nb.njit(cache=True, nogil=True)
def _account(
    ee: np.ndarray,
    target: np.ndarray,
    pair_distance: np.ndarray,
    settings: np.ndarray,
    stepping: np.ndarray,
    distance: np.ndarray,
    costs: np.ndarray,
    reward: np.ndarray,
    totals: np.ndarray,
    min_distance: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """After a step: :func:`_distance_and_collision` then :func:`_reward_and_totals`, in one call.

    ``settings``: the collision tolerance [m], the distance weight [1/m], the
    success bonus, the success radius [m] and the reward offset.
    """
    _distance_and_collision(ee, target, pair_distance, settings[0], stepping, distance, costs, min_distance)
    _reward_and_totals(distance, costs, stepping, settings[1], settings[2], settings[3], settings[4], reward, totals)


def keyframe_configuration(model: mujoco.MjModel, keyframe: int | str | None, limits: JointLimits) -> FloatArray | None:
    """The arm part ``qpos[:n]`` [rad] of a keyframe given by name or index, or ``None`` for ``None``.

    Raises:
        InvalidConfigError: the model has no such keyframe, or its arm part
            leaves the joint position limits.
    """
    if keyframe is None:
        return None
    names = [model.key(i).name for i in range(model.nkey)]
    if isinstance(keyframe, str) and keyframe in names:
        index = names.index(keyframe)
    elif isinstance(keyframe, int | np.integer) and not isinstance(keyframe, bool) and 0 <= keyframe < model.nkey:
        index = int(keyframe)
    else:
        raise InvalidConfigError(
            f"start_keyframe must name a keyframe of the model or be an index in [0, {model.nkey}); "
            f"its keyframes are {names}, got {keyframe!r}"
        )
    q = np.array(model.key_qpos[index, : limits.n], dtype=np.float64)
    if np.any(q < limits.q_min) or np.any(q > limits.q_max):
        raise InvalidConfigError(f"start_keyframe {keyframe!r}: its arm configuration {q} leaves the joint ranges")
    return q


def raw_operational_command(jacobian: FloatArray, xdot: FloatArray) -> FloatArray:
    r"""The raw arm's command [rad/s] for an end-effector velocity: ``Jᵀ(JJᵀ + λ²I)⁻¹ẋ``, ``λ = RAW_DAMPING``."""
    return weighted_solve(jacobian, np.ones(jacobian.shape[-1]), RAW_DAMPING, xdot)


def outside(x: FloatArray, lo: FloatArray, hi: FloatArray, tol: float) -> FloatArray:
    """1.0 where a vector (..., n) leaves ``[lo - tol, hi + tol]`` on any joint, else 0.0; shape (...,)."""
    return ((x < lo - tol) | (x > hi + tol)).any(axis=-1).astype(np.float64)


def _finite(name: str, value: float) -> float:
    x = float(value)
    if not np.isfinite(x):
        raise InvalidConfigError(f"{name} must be a finite number, got {value!r}")
    return x

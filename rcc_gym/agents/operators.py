r"""Scripted operators and adversaries: ``agent(obs) -> action`` on any rcc env.

Each operator is built for one env (it reads the env's action type, limits
and kinematics through ``env.unwrapped``) and seeded; :meth:`Operator.reset`
starts a new episode. They model what a filter must survive: an RL agent
exploring at random, a person slamming a joystick, an adversary; and what a
greedy controller reaches (:class:`ProportionalOperator`). The paper's own
operator is :class:`rcc_gym.paper.operators.PaperOperator`.

Every agent has ``reset()`` and ``agent(obs) -> action``; :class:`ModelAgent`
and :class:`PolicyAgent` make one of a stable-baselines3 model.
"""

from __future__ import annotations

import json
import zipfile
from typing import Any

import gymnasium as gym
import numpy as np

from rcc_gym.agents.normalization import predict
from rcc_gym.envs.reach import ArmReachEnv
from rcc_gym.errors import InvalidConfigError


class Operator:
    """Base class: holds the env's base and a seeded generator."""

    name = "operator"

    start: np.ndarray | None = None
    """Configuration [rad] each episode starts from (``env.reset(options={"q": start})``); ``None``: the env's draw."""

    def __init__(self, env: gym.Env, seed: int | None = None) -> None:
        arm = env.unwrapped
        if not isinstance(arm, ArmReachEnv):
            raise TypeError(f"operators drive rcc_gym envs, got {arm!r}")
        self.arm: ArmReachEnv = arm
        self.shape = arm.action_space.shape
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Start a new episode (called after ``env.reset``)."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class RandomOperator(Operator):
    """Uniform actions in [-1, 1]: an RL agent's most random exploration."""

    name = "random"

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, self.shape).astype(np.float32)


class BangBangOperator(Operator):
    """Full-scale ±1 on every axis, each flipping with probability ``switch`` per step."""

    name = "bangbang"

    def __init__(self, env: gym.Env, seed: int | None = None, switch: float = 0.05) -> None:
        super().__init__(env, seed)
        self.switch = switch
        self.reset()

    def reset(self) -> None:
        self.action = self.rng.choice([-1.0, 1.0], self.shape).astype(np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        flip = self.rng.random(self.shape) < self.switch
        self.action = np.where(flip, -self.action, self.action).astype(np.float32)
        return self.action.copy()


class RecklessOperator(Operator):
    r"""Full speed straight through the wall, or out of reach where there is none.

    Operational: the end effector is driven at full speed (on its largest
    axis) toward a point behind the wall's centre, as seen from the base
    (wall env), or 3 m away in a random direction. Joint velocity: every joint
    at full speed in a random direction held for the episode. Hybrid: both.
    """

    name = "reckless"

    def __init__(self, env: gym.Env, seed: int | None = None) -> None:
        super().__init__(env, seed)
        self.goal: np.ndarray | None = None
        self.direction: np.ndarray | None = None

    def reset(self) -> None:
        arm = self.arm
        self.goal = self.direction = None
        if arm.action_type != "operational":
            self.direction = self.rng.choice([-1.0, 1.0], arm.n).astype(np.float32)
        if arm.action_type == "joint_velocity":
            return
        if len(arm.kinematics.obstacles):
            centre = arm.data.geom_xpos[arm.kinematics.obstacles[0]]
            behind = centre + (centre - arm.data.xpos[0]) * np.array([1.0, 1.0, 0.0])
            self.goal = behind[arm.kinematics.task_axes]
        else:
            d = self.rng.normal(size=arm.m)
            self.goal = 3.0 * d / np.linalg.norm(d)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.goal is None and self.direction is None:
            self.reset()
        if self.goal is None:
            return self.direction.copy()
        delta = self.goal - self.arm.ee_position
        ee = (delta / max(np.max(np.abs(delta)), 1e-9)).astype(np.float32)
        return ee if self.direction is None else np.concatenate([ee, self.direction])  # hybrid: both


class LimitSeekerOperator(Operator):
    r"""Full speed toward the nearest joint limit of every joint.

    Joint velocity: ``a_i = sign(q_i - mid_i)``. Operational: the end-effector
    velocity that this joint motion would produce, ``J·sign(q - mid)``, scaled
    to full speed on its largest axis. Hybrid: both.
    """

    name = "limit_seeker"

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        lim = self.arm.limits
        toward = np.where(self.arm.q >= 0.5 * (lim.q_min + lim.q_max), 1.0, -1.0)
        if self.arm.action_type == "joint_velocity":
            return toward.astype(np.float32)
        xdot = self.arm.kinematics.ee_jacobian(self.arm.data) @ toward
        ee = (xdot / max(np.max(np.abs(xdot)), 1e-9)).astype(np.float32)
        return np.concatenate([ee, toward.astype(np.float32)]) if self.arm.action_type == "hybrid" else ee


class ProportionalOperator(Operator):
    r"""A proportional end-effector controller, ``a = clip(gain·(x* − x)/ee_speed, −1, 1)``.

    It heads straight for the target, at full speed from ``ee_speed/gain``
    [m] away (10 cm on the 3R at the default gain): a greedy controller, the
    yardstick of the RL success rates (``benchmarks/reach_ceiling.py``) and
    of the start curriculum (:mod:`rcc_gym.train.curriculum`). Operational
    actions, or hybrid ones with the joint part at 0; ``x* − x`` is read
    from the observation's last ``m`` entries, so :meth:`predict` (SB3's
    signature) also takes a batch of observations of the batched env.

    Args:
        env: the env (its ``m`` and ``ee_speed`` are read once).
        seed: unused (the controller is deterministic).
        gain: proportional gain [1/s], > 0.
    """

    name = "proportional"

    def __init__(self, env: gym.Env, seed: int | None = None, gain: float = 5.0) -> None:
        super().__init__(env, seed)
        if self.arm.action_type == "joint_velocity":
            raise InvalidConfigError(
                "the proportional operator needs operational or hybrid actions, got joint_velocity"
            )
        if not (isinstance(gain, int | float) and not isinstance(gain, bool) and gain > 0.0):
            raise InvalidConfigError(f"gain must be a number > 0 [1/s], got {gain!r}")
        self.gain = float(gain)
        self.m, self.n = self.arm.m, self.arm.n
        self.scale = gain / self.arm.ee_speed
        self.hybrid = self.arm.action_type == "hybrid"

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """The operational action for ``obs`` (shape (..., obs_dim)), and no recurrent state."""
        return np.clip(self.scale * obs[..., -self.m :], -1.0, 1.0), None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = self.predict(obs)[0].astype(np.float32)
        return np.concatenate([action, np.zeros(self.n, np.float32)]) if self.hybrid else action


class ModelAgent:
    """A stable-baselines3 model in memory (or anything with its ``predict``) as an agent: one action per step.

    A model trained with ``normalize`` scales its observations itself
    (:func:`rcc_gym.agents.normalization.predict`).
    """

    name = "model"

    def __init__(self, model: Any, deterministic: bool = True) -> None:
        self.model, self.deterministic = model, deterministic

    def reset(self) -> None:
        """Nothing to forget."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return predict(self.model, obs, self.deterministic)


class HeldActions:
    """An agent that decides every ``action_repeat`` control periods and holds its action in between, as trained.

    Subclasses set ``action_repeat`` and give :meth:`decide`; :meth:`reset` after each ``env.reset``.
    """

    action_repeat: int = 1
    _held: np.ndarray | None = None
    _age: int = 0

    def decide(self, obs: Any) -> np.ndarray:
        """One decision for ``obs``."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget the held action."""
        self._held, self._age = None, 0

    def __call__(self, obs: Any) -> np.ndarray:
        if self._held is None or self._age >= self.action_repeat:
            self._held, self._age = np.asarray(self.decide(obs), dtype=np.float32), 0
        self._age += 1
        return self._held.copy()


class PolicyAgent(HeldActions):
    """A trained stable-baselines3 policy loaded from a ``.zip`` (deterministic actions).

    A model trained with ``action_repeat = k`` (``python -m train`` saves it in
    the ``.zip``) is asked for an action every ``k`` control periods, and its
    action is held in between, as in training; one trained with ``normalize``
    scales its observations as in training (:mod:`rcc_gym.agents.normalization`).
    """

    name = "policy"

    def __init__(self, env: gym.Env, path: str, seed: int | None = None) -> None:
        algos = _model_classes(path)
        errors: list[str] = []
        for algo in algos:
            try:
                # A replay buffer is of no use to act, and a HerReplayBuffer could not be built without the
                # training env: load SAC models (HER or not) with a plain one.
                self.model: Any = algo.load(path, device="cpu", custom_objects=_NO_REPLAY_BUFFER)
                break
            except Exception as exc:  # noqa: BLE001 - try the next algorithm, report all at the end
                errors.append(f"{algo.__name__}: {exc}")
        else:
            raise ValueError(f"cannot load a model from {path!r}: {'; '.join(errors)}")
        self.name = path
        self.action_repeat = int(getattr(self.model, "action_repeat", 1))

    def decide(self, obs: np.ndarray) -> np.ndarray:
        """The model's deterministic action (observations scaled as in training)."""
        return predict(self.model, obs)


def _model_classes(path: str) -> list[Any]:
    """The SB3 classes to load ``path`` with: TQC for a TQC policy (read off the archive), else SAC, then PPO."""
    from stable_baselines3 import PPO, SAC

    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = str(data.get("policy_class", {}).get("__module__", ""))
    except (OSError, KeyError, ValueError, AttributeError, zipfile.BadZipFile):
        module = ""  # the loaders below say what is wrong with the file
    if module.startswith("sb3_contrib.tqc"):
        from rcc_gym.extras import require

        require("sb3_contrib", "train", f"agent {path} (a TQC policy)", load=False)
        from sb3_contrib import TQC

        return [TQC]
    return [SAC, PPO]


_NO_REPLAY_BUFFER = {"replay_buffer_class": None, "replay_buffer_kwargs": {}, "buffer_size": 1}
"""What ``PolicyAgent`` loads in place of a saved model's replay buffer settings (SB3 ``custom_objects``)."""


def training_env_options(path: str, safety_filter: str) -> dict[str, Any]:
    """``gym.make`` options of the training run (``python -m train``) that an evaluation of its policy shares.

    The action and observation types, and the filter options (``filter_kwargs``: the recipe's
    ``q_b`` choice, say) when ``safety_filter`` is the filter it was trained
    through. Empty for a model that ``python -m train`` did not save. Reads
    the archive's ``data`` entry only, not the network's weights.
    """
    from stable_baselines3.common.save_util import json_to_data

    try:
        with zipfile.ZipFile(path) as archive:
            data = json_to_data(archive.read("data").decode())
    except (OSError, KeyError, zipfile.BadZipFile, ValueError) as exc:
        raise InvalidConfigError(f"agent: {path!r} is not a stable-baselines3 model archive ({exc})") from exc
    trained = (data or {}).get("training_env_kwargs") or {}
    options = {key: trained[key] for key in ("action_type", "observation_type") if key in trained}
    if trained.get("safety_filter") == safety_filter and trained.get("filter_kwargs"):
        options["filter_kwargs"] = dict(trained["filter_kwargs"])
    return options

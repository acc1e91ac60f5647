"""The common shape of every action filter: action -> joint command -> executed step."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from rcc_gym.control.limits import FloatArray
from rcc_gym.envs.arm_batch import ArmBatch
from rcc_gym.envs.reach import ACTION_TYPES, ArmReachEnv
from rcc_gym.errors import InvalidConfigError
from rcc_gym.wrappers.commands import BatchCommand, ClipCommand


class CommandFilter(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Base of the filters: turns a validated action into the joint command to execute.

    The wrapper must sit directly on an :class:`~rcc_gym.envs.reach.ArmReachEnv`
    (``gym.make`` puts it there, inside ``TimeLimit`` and SB3's ``Monitor``). Its
    ``step`` validates a copy of the action (the caller's array is never
    edited), asks :meth:`command` for the joint velocity, and has the env
    execute it; the env, not the filter, accounts for violations. The filter's
    memory is the env's current velocity ``env.v`` (the previous command).
    """

    name = "base"
    action_types: tuple[str, ...] = ACTION_TYPES
    """The env action types this filter takes (others are refused at construction)."""

    def __init__(self, env: gym.Env, **kwargs: Any) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, **kwargs)
        gym.Wrapper.__init__(self, env)
        if not isinstance(env, ArmReachEnv):
            raise InvalidConfigError(f"{type(self).__name__} must wrap an ArmReachEnv directly, got {env!r}")
        if env.action_type not in self.action_types:
            raise InvalidConfigError(
                f"{type(self).__name__} takes action_type in {self.action_types}, got {env.action_type!r}"
            )
        self.arm: ArmReachEnv = env
        self.command_seconds = 0.0  # wall time spent in command(), for benchmarks (kept out of info)
        self.command_calls = 0

    def command(self, action: np.ndarray) -> tuple[FloatArray, dict[str, Any]]:
        """Joint command [rad/s] for a validated action, and the filter's info entries."""
        raise NotImplementedError

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        checked = self.arm.check_action(action)
        start = time.perf_counter()
        v, filter_info = self.command(checked)
        self.command_seconds += time.perf_counter() - start
        self.command_calls += 1
        return self.arm.execute_command(np.asarray(v, dtype=np.float64), filter_info)

    def desired_target(self, action: np.ndarray) -> FloatArray:
        """Task position one period ahead at the asked end-effector velocity [m]."""
        return self.arm.ee_position + self.arm.ee_velocity_request(action) * self.arm.dt


class BatchedCommandFilter(CommandFilter):
    """A filter whose law is a batched command maker of :mod:`rcc_gym.wrappers.commands`, run on a batch of one."""

    def __init__(self, env: gym.Env, make_maker: Callable[[ArmBatch], BatchCommand], **kwargs: Any) -> None:
        super().__init__(env, **kwargs)  # checks the env first
        self.maker = make_maker(self.arm.batch)

    def command(self, action: np.ndarray) -> tuple[FloatArray, dict[str, Any]]:
        return self.maker.command_one(self.arm.batch, action)


class ClipFilter(BatchedCommandFilter):
    """Naive per-joint clipping of the raw command to the velocity limits (7) only."""

    name = "clip"

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env, lambda batch: ClipCommand())

"""The paper's filter as a Gymnasium wrapper."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from rcc_gym.wrappers.base import BatchedCommandFilter
from rcc_gym.wrappers.commands import RccCommand


class SafetyFilter(BatchedCommandFilter):
    r"""Keep every action constraint-compliant: compatible constraints + displaced configuration.

    Every step, the action (operational, joint-velocity or hybrid, as the
    env takes) is turned into the joint command of :class:`rcc_gym.control.RccFilter`
    from the env's state ``(q, v(k-1))``, its end-effector Jacobian and, in
    scenes with obstacles, its link/obstacle pairs. The law is
    :class:`~rcc_gym.wrappers.commands.RccCommand`, the same object the batched
    env runs on ``N`` rows, here on the env's batch of one. The keyword
    arguments are those of :class:`~rcc_gym.control.RccFilter`, with the
    paper's values as defaults (first simulation; the wall env passes the
    second one's).

    A hybrid action is the operational request ``ẋ + J·v_q`` with ``v_q``
    asked in the task's null space (``null_velocity``): where nothing binds
    (``p = 1``) and every joint has the same room, the command is
    ``v_q + J⁺ẋ``, what the raw arm executes.

    ``info`` gains ``filter_p`` (the scaling factor (26)), ``filter_braking``
    (joints braking by (17)), ``filter_triggered`` (obstacle pairs whose test
    (16) fired), ``filter_fallback`` (the command is the maximal deceleration
    because no scaled command satisfied every row: a state set from outside,
    or an obstacle row violated at ``q_b``) and ``filter_incompatible`` (the
    command still breaks a row: reported, never silent).
    """

    name = "rcc"

    def __init__(self, env: gym.Env, **options: Any) -> None:
        # The options and their defaults are RccFilter's, written once there.
        super().__init__(env, lambda batch: RccCommand(batch, **options), **options)
        self.filter = self.maker.filter
        self.fallbacks = 0

    def command(self, action: Any) -> tuple[Any, dict[str, Any]]:
        v, info = super().command(action)
        self.fallbacks += info["filter_fallback"]
        return v, info

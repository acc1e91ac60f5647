r"""Goal-conditioned envs: Gymnasium-Robotics' ``Dict`` observation and ``compute_reward``, for HER.

``gym.make(id, observation_type="goal")`` builds a :class:`GoalArmReachEnv`
and ``gym.make_vec(id, N, observation_type="goal")`` a
:class:`GoalArmReachVectorEnv`. Both are the plain envs — the same
:class:`~rcc_gym.envs.arm_batch.ArmBatch` builds the observation and the
reward — plus the one method a goal-conditioned env has:

``compute_reward(achieved_goal, desired_goal, info)``
    the reward of a step that ends with the end effector at
    ``achieved_goal`` when the target is ``desired_goal`` [m], for goals of
    shape (m,) (a float) or (..., m) (an array of shape (...,)), as SB3's
    ``HerReplayBuffer`` passes them. It is equal, bit for bit, to the reward
    the step returned (:meth:`ArmBatch.compute_reward
    <rcc_gym.envs.arm_batch.ArmBatch.compute_reward>`): the reward is a
    function of the two goals alone, ``-distance_weight·‖x* − x‖ +
    success_bonus·[‖x* − x‖ < success_radius]`` (the sparse reward:
    ``[‖x* − x‖ < success_radius] − 1``); ``info`` is not read. The
    costs are not part of the reward, and ``joint_shaping``, the one reward
    term that depends on more (the configuration the target was drawn from),
    is refused with ``observation_type="goal"``.

What HER relabels is then exactly what the env would have rewarded: the
relabelled transition is a step of the same arm, from the same state, with
the same executed command, toward another target — the filter's command does
not depend on the target (the action does, and it is kept), so the costs
and the next state are those of the stored transition.

The ``observation`` entry is ``[q, v]``: it holds nothing of the target, which
lives in ``desired_goal`` only, so that a relabelled goal leaves no trace of
the old one in the policy's input (the flat observation's ``x*`` and
``x* − x`` would).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rcc_gym.envs.reach import ArmReachEnv
from rcc_gym.envs.vector import ArmReachVectorEnv
from rcc_gym.errors import InvalidConfigError

GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")
"""The entries of a goal observation."""


def _goal_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    if kwargs.get("observation_type", "goal") != "goal":
        raise InvalidConfigError(f"observation_type must be 'goal' for a goal env, got {kwargs['observation_type']!r}")
    return kwargs | {"observation_type": "goal"}


def _reward(env: ArmReachEnv | ArmReachVectorEnv, achieved_goal: Any, desired_goal: Any) -> float | np.ndarray:
    reward = env.batch.compute_reward(achieved_goal, desired_goal)
    return float(reward) if reward.ndim == 0 else reward


class GoalArmReachEnv(ArmReachEnv):
    """:class:`~rcc_gym.envs.reach.ArmReachEnv` with ``observation_type="goal"`` and ``compute_reward``.

    Args: those of :class:`~rcc_gym.envs.reach.ArmReachEnv`; ``observation_type`` is ``"goal"``.
    """

    def __init__(self, robot: Any, **kwargs: Any) -> None:
        super().__init__(robot, **_goal_kwargs(kwargs))

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> float | np.ndarray:
        """The step reward for goals (m,) or (..., m) [m]: a float, or an array (...,) (see the module docstring)."""
        return _reward(self, achieved_goal, desired_goal)


class GoalArmReachVectorEnv(ArmReachVectorEnv):
    """:class:`~rcc_gym.envs.vector.ArmReachVectorEnv` with ``observation_type="goal"`` and ``compute_reward``.

    Its observations are a dict of ``observation`` (N, 2n), ``achieved_goal``
    and ``desired_goal`` (N, m); ``compute_reward`` takes goals of shape (N, m)
    (or any (..., m)) and gives the rewards the step returned.
    """

    def __init__(self, num_envs: int, *args: Any, **kwargs: Any) -> None:
        super().__init__(num_envs, *args, **_goal_kwargs(kwargs))

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> float | np.ndarray:
        """The step rewards for goals (..., m) [m] (see the module docstring)."""
        return _reward(self, achieved_goal, desired_goal)

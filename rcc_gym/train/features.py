r"""Features extractors: the joint velocities left out; the goal's offset added.

The observation of :class:`~rcc_gym.envs.reach.ArmReachEnv` is ``[q, v, x, x*,
x* − x]`` with ``v`` (indices ``n : 2n``) the last executed command. A
demonstrator's next action is close to its last one, so a policy cloned from
demonstrations can fit them through ``v`` alone (the copycat shortcut of
behaviour cloning) and then, acting on its own, keeps doing what it did.
:class:`WithoutJointVelocities` removes ``v`` before the networks, so the
policy's action is a function of ``q``, ``x`` and ``x*``: the inputs the
nearest-configuration teacher's action depends on.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from rcc_gym.errors import InvalidConfigError


class GoalOffset(BaseFeaturesExtractor):
    """``[observation, achieved_goal, desired_goal, desired_goal − achieved_goal]``, flattened, (2n + 3m,).

    Args:
        observation_space: a goal env's ``Dict`` observation space (``observation`` (2n,), the goals (m,)).
    """

    def __init__(self, observation_space: gym.spaces.Dict) -> None:
        keys = ("observation", "achieved_goal", "desired_goal")
        if not isinstance(observation_space, gym.spaces.Dict) or set(observation_space.spaces) != set(keys):
            raise InvalidConfigError(f"GoalOffset needs a Dict observation space with the entries {keys}")
        sizes = [int(np.prod(observation_space[key].shape)) for key in keys]
        super().__init__(observation_space, sizes[0] + 3 * sizes[1])

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        achieved, desired = observations["achieved_goal"], observations["desired_goal"]
        flat = observations["observation"].flatten(1)
        return torch.cat([flat, achieved.flatten(1), desired.flatten(1), (desired - achieved).flatten(1)], dim=1)


class WithoutJointVelocities(BaseFeaturesExtractor):
    """The flat observation (obs_dim,) without entries ``n : 2n``: features of shape (obs_dim − n,).

    Args:
        observation_space: the env's ``Box`` observation space, (2n + 3m,).
        n: number of joints.
    """

    def __init__(self, observation_space: gym.spaces.Box, n: int) -> None:
        dim = int(np.prod(observation_space.shape))
        if len(observation_space.shape) != 1 or isinstance(n, bool) or not isinstance(n, int) or not 0 < 2 * n < dim:
            raise InvalidConfigError(f"n must be an integer with 0 < 2n < obs_dim = {dim}, got {n!r}")
        super().__init__(observation_space, dim - n)
        keep = np.r_[0:n, 2 * n : dim]
        self.register_buffer("keep", torch.as_tensor(keep, dtype=torch.long), persistent=False)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations.index_select(-1, self.keep)

"""Hold each action for several control periods: the agent decides slower than the filter runs."""

from __future__ import annotations

import numbers
from typing import Any

import gymnasium as gym
import numpy as np

from rcc_gym.envs.reach import COST_KINDS
from rcc_gym.errors import InvalidConfigError


class ActionRepeat(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Apply each action for ``repeat`` control periods of the wrapped env.

    The filter and the arm still run at every period ``dt`` (0.01 s): only the
    agent decides every ``repeat·dt``. Wrap the env returned by ``gym.make``
    (outside its ``TimeLimit``), so that episodes keep their length in seconds::

        env = ActionRepeat(gym.make("RCC-3R-Reach-v0"), repeat=4)   # 75 decisions of 0.04 s

    A substep that ends the episode ends the repetition. The step returns the
    last observation, the *sum* of the rewards (``reward="sum"``) or the last
    substep's reward (``reward="last"``), and the last info with the
    per-step costs replaced by counts over the substeps: ``cost_<kind>`` is the
    number of periods that broke that limit, ``cost`` their sum,
    ``control_steps`` the periods executed and ``violating_control_steps``
    those with any violation. The ``episode_cost*`` totals are the env's own.

    ``reward="last"`` is how Gymnasium-Robotics' Fetch tasks decide at 25 Hz
    over a faster simulation: the decision's reward is that of the state it
    ends in. On a goal env (``observation_type="goal"``) it is then exactly
    ``compute_reward(achieved_goal, desired_goal, info)`` of the returned
    observation, which HER's relabelling needs; the sum is not (it depends on
    the substeps' states), so a goal env refuses ``reward="sum"``.

    Args:
        env: an rcc_gym env (its info has the ``cost_<kind>`` keys).
        repeat: periods per action, an int >= 1.
        reward: ``"sum"`` or ``"last"`` (``"last"`` by default on a goal env, else ``"sum"``).
    """

    def __init__(self, env: gym.Env, repeat: int = 4, reward: str | None = None) -> None:
        if not (isinstance(repeat, numbers.Integral) and not isinstance(repeat, bool) and repeat >= 1):
            raise InvalidConfigError(f"repeat must be an int >= 1, got {repeat!r}")
        goal = getattr(env.unwrapped, "observation_type", "flat") == "goal"
        reward = ("last" if goal else "sum") if reward is None else reward
        if reward not in ("sum", "last"):
            raise InvalidConfigError(f"reward must be 'sum' or 'last', got {reward!r}")
        if goal and reward == "sum" and repeat > 1:
            raise InvalidConfigError(
                "reward must be 'last' on a goal env: a sum over the substeps is no goal's reward (compute_reward)"
            )
        gym.utils.RecordConstructorArgs.__init__(self, repeat=int(repeat), reward=reward)
        gym.Wrapper.__init__(self, env)
        self.repeat = int(repeat)
        self.reward = reward

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        counts = dict.fromkeys(COST_KINDS, 0.0)
        total, steps, violating = 0.0, 0, 0
        for _ in range(self.repeat):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total = total + float(reward) if self.reward == "sum" else float(reward)
            steps += 1
            violating += int(info["cost"] > 0.0)
            for kind in COST_KINDS:
                counts[kind] += info[f"cost_{kind}"]
            if terminated or truncated:
                break
        info = dict(info)
        for kind in COST_KINDS:
            info[f"cost_{kind}"] = counts[kind]
        info["cost"] = float(sum(counts.values()))
        info["control_steps"] = steps
        info["violating_control_steps"] = violating
        return obs, total, terminated, truncated, info

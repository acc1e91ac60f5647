"""A start curriculum: train more often on the episodes that a greedy controller misses.

Through the filter, most of the reach episodes that the policies miss are
posture traps (README, "Reinforcement learning"): heading straight for the
target, the arm turns a joint into its range limit short of it, and only a
detour gets it out. Those episodes are a minority of uniform draws (about
one in four on the 3R, one in six on the 7R), so PPO sees few of them. The
``hard_starts`` key of a block (``{episodes: E, fraction: f}``) runs the
proportional end-effector controller
:class:`~rcc_gym.agents.ProportionalOperator` through the
training filter on ``E`` fresh episodes, keeps those it misses in a
:class:`~rcc_gym.envs.vector.StartPool`, and every training reset replays
one of them with probability ``f``. Evaluations keep the uniform draws.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rcc_gym.agents import ProportionalOperator
from rcc_gym.envs.vector import StartPool
from rcc_gym.errors import InvalidConfigError
from rcc_gym.evaluation import batched_episodes

CURRICULUM_SEED_OFFSET = 2_000_000
"""Seeds of the curriculum's episodes start here: apart from the evaluation seeds (``1_000_000 + i``)."""


def proportional(env_id: str, gain: float = 5.0) -> ProportionalOperator:
    """The proportional controller for the arm of ``env_id`` (read from a raw env, closed again)."""
    env = gym.make(env_id, safety_filter=None, action_type="operational")
    try:
        return ProportionalOperator(env, gain=gain)
    finally:
        env.close()


def parse_hard_starts(value: Any) -> tuple[int, float] | None:
    """``(episodes, fraction)`` of a block's ``hard_starts`` value, ``None`` when absent or ``None``."""
    if value is None:
        return None
    if not isinstance(value, dict) or set(value) != {"episodes", "fraction"}:
        raise InvalidConfigError(f"hard_starts must be a mapping with keys 'episodes' and 'fraction', got {value!r}")
    episodes, fraction = value["episodes"], value["fraction"]
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise InvalidConfigError(f"hard_starts.episodes must be an int >= 1, got {episodes!r}")
    if isinstance(fraction, bool) or not isinstance(fraction, int | float) or not 0.0 <= fraction <= 1.0:
        raise InvalidConfigError(f"hard_starts.fraction must be a number in [0, 1], got {fraction!r}")
    return episodes, float(fraction)


def greedy_misses(
    env_id: str,
    episodes: int,
    fraction: float,
    seed: int = 0,
    gain: float = 5.0,
    num_envs: int = 256,
    **env_kwargs: Any,
) -> StartPool:
    """The episodes among ``episodes`` fresh ones that :class:`~rcc_gym.agents.ProportionalOperator` misses, as a pool.

    Runs the batched env of ``env_id`` with ``env_kwargs`` (the training
    filter and its options; the action type is operational) for full episodes
    of ``max_episode_steps``; episode ``j`` is seeded
    ``CURRICULUM_SEED_OFFSET + 100_000·seed + j``. A miss ends farther than the
    success radius from its target. Raises ``InvalidConfigError`` when the
    controller misses none (there is nothing to replay).
    """
    kwargs = env_kwargs | {"action_type": "operational"}
    kwargs.pop("success_bonus", None)  # the reward does not matter here
    controller = proportional(env_id, gain)
    starts, targets = [], []
    first = CURRICULUM_SEED_OFFSET + 100_000 * seed
    for venv, obs in batched_episodes(env_id, episodes, first, num_envs, kwargs):
        batched = venv.unwrapped
        q0, q_target = batched.q.copy(), batched.target_configuration.copy()
        for _ in range(batched.max_episode_steps):
            obs, _, _, _, info = venv.step(controller.predict(obs)[0])
        missed = ~info["is_success"]
        starts.append(q0[missed])
        targets.append(q_target[missed])
    pool_starts, pool_targets = np.concatenate(starts), np.concatenate(targets)
    if not len(pool_starts):
        raise InvalidConfigError(f"hard_starts: the controller missed none of {episodes} episodes of {env_id}")
    return StartPool(pool_starts, pool_targets, fraction)

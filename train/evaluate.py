"""Evaluate a policy on an rcc_gym env: success, final distance and constraint violations by kind."""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym
import numpy as np

import rcc_gym  # noqa: F401  (registers the env ids)
from rcc_gym.envs import COST_KINDS
from rcc_gym.errors import InvalidConfigError


class Predictor(Protocol):
    """Anything with SB3's ``predict`` (a model or a policy)."""

    def predict(self, observation: np.ndarray, *args: Any, **kwargs: Any) -> tuple[np.ndarray, Any]:
        """Action for ``observation`` and a recurrent state."""
        ...


def count_costs(counts: dict[str, int], info: dict[str, Any]) -> None:
    """Add the step costs of ``info`` (``info["cost_<kind>"]``, 0/1) to ``counts``, in place.

    Raises:
        InvalidConfigError: ``info`` lacks a cost key (the env is not an rcc_gym env).
    """
    for kind in COST_KINDS:
        try:
            counts[kind] += int(info[f"cost_{kind}"] > 0.0)
        except KeyError as exc:
            raise InvalidConfigError(f"env info has no 'cost_{kind}' key; keys: {sorted(info)}") from exc


def evaluate_policy_with_costs(
    model: Predictor,
    env_id: str,
    episodes: int,
    seed: int,
    deterministic: bool = True,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """Run ``episodes`` full episodes of ``model`` in a fresh ``gym.make(env_id, **env_kwargs)``.

    Episode ``i`` is reset with seed ``seed + i``, so the same ``seed`` gives the
    same starts and targets for every model.

    Args:
        model: an SB3 model (or anything with its ``predict``).
        env_id: a registered env id, e.g. ``"RCC-3R-Reach-v0"``.
        episodes: number of episodes, >= 1.
        seed: seed of the first episode.
        deterministic: use the mean action (SB3's ``deterministic=True``).
        env_kwargs: ``gym.make`` options (``safety_filter``, ``action_type``, ``filter_kwargs``...).

    Returns:
        ``episodes``; ``success_rate`` (fraction of episodes whose *last* step
        has ``is_success``, as SB3 counts it); ``mean_final_distance`` and
        ``std_final_distance`` [m]; ``mean_return``; ``mean_episode_length``
        [steps]; ``violations`` (steps that broke each limit, by kind, summed
        over all episodes); ``violating_steps`` (steps with any violation);
        ``steps``.
    """
    if not (isinstance(episodes, int) and episodes >= 1):
        raise InvalidConfigError(f"episodes must be an int >= 1, got {episodes!r}")
    env = gym.make(env_id, **env_kwargs)
    violations = dict.fromkeys(COST_KINDS, 0)
    successes, distances, returns, lengths = [], [], [], []
    violating = 0
    try:
        for i in range(episodes):
            obs, info = env.reset(seed=seed + i)
            done, ret, length = False, 0.0, 0
            while not done:
                action, _ = model.predict(obs, deterministic=deterministic)
                obs, reward, terminated, truncated, info = env.step(action)
                count_costs(violations, info)
                violating += int(info["cost"] > 0.0)
                ret += float(reward)
                length += 1
                done = terminated or truncated
            successes.append(bool(info["is_success"]))
            distances.append(float(info["distance"]))
            returns.append(ret)
            lengths.append(length)
    finally:
        env.close()
    return {
        "episodes": episodes,
        "success_rate": float(np.mean(successes)),
        "mean_final_distance": float(np.mean(distances)),
        "std_final_distance": float(np.std(distances)),
        "mean_return": float(np.mean(returns)),
        "mean_episode_length": float(np.mean(lengths)),
        "violations": violations,
        "violating_steps": violating,
        "steps": int(sum(lengths)),
    }

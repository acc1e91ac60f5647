"""Evaluate a policy on an rcc_gym env: success, final distance and constraint violations by kind."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

import rcc_gym  # noqa: F401  (registers the env ids)
from rcc_gym.agents.normalization import predict
from rcc_gym.control import JointLimits
from rcc_gym.envs import COST_KINDS
from rcc_gym.errors import InvalidConfigError
from rcc_gym.wrappers import ActionRepeat

AT_LIMIT = 0.02
"""Distance [rad] to a position limit under which a joint counts as at the limit (past it counts too)."""


def at_a_limit(q: np.ndarray, limits: JointLimits) -> bool | np.ndarray:
    """Whether a joint of ``q`` [rad] is within :data:`AT_LIMIT` of a position limit, or past it.

    ``q`` of shape (n,) gives a bool, a batch (N, n) a bool array (N,).
    """
    near = np.any(np.minimum(q - limits.q_min, limits.q_max - q) < AT_LIMIT, axis=-1)
    return bool(near) if near.ndim == 0 else near


class Predictor(Protocol):
    """Anything with SB3's ``predict`` (a model or a policy)."""

    def predict(self, observation: np.ndarray, *args: Any, **kwargs: Any) -> tuple[np.ndarray, Any]:
        """Action for ``observation`` and a recurrent state."""
        ...


def count_costs(counts: dict[str, int], info: dict[str, Any]) -> None:
    """Add the step costs of ``info`` to ``counts``, in place.

    ``info["cost_<kind>"]`` is 0/1 for one control period, or a count of
    periods behind :class:`~rcc_gym.wrappers.ActionRepeat`.

    Raises:
        InvalidConfigError: ``info`` lacks a cost key (the env is not an rcc_gym env).
    """
    for kind in COST_KINDS:
        try:
            counts[kind] += int(round(info[f"cost_{kind}"]))
        except KeyError as exc:
            raise InvalidConfigError(f"env info has no 'cost_{kind}' key; keys: {sorted(info)}") from exc


def control_steps(info: dict[str, Any]) -> tuple[int, int]:
    """(control periods, periods with a violation) of one env step (several behind ``ActionRepeat``)."""
    if "control_steps" in info:
        return int(info["control_steps"]), int(info["violating_control_steps"])
    return 1, int(info["cost"] > 0.0)


def evaluate_policy_with_costs(
    model: Predictor,
    env_id: str,
    episodes: int,
    seed: int,
    deterministic: bool = True,
    action_repeat: int = 1,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """Run ``episodes`` full episodes of ``model`` in a fresh ``gym.make(env_id, **env_kwargs)``.

    Episode ``i`` is reset with seed ``seed + i``, so the same ``seed`` gives the
    same starts and targets for every model.

    Args:
        model: an SB3 model (or anything with its ``predict``); one trained with
            ``normalize`` scales the observations itself (:mod:`rcc_gym.agents.normalization`).
        env_id: a registered env id, e.g. ``"RCC-3R-Reach-v0"``.
        episodes: number of episodes, >= 1.
        seed: seed of the first episode.
        deterministic: use the mean action (SB3's ``deterministic=True``).
        action_repeat: control periods per action (:class:`~rcc_gym.wrappers.ActionRepeat`).
        env_kwargs: ``gym.make`` options (``safety_filter``, ``action_type``, ``filter_kwargs``...).

    Returns:
        ``episodes``; ``success_rate`` (fraction of episodes whose *last* step
        has ``is_success``, as SB3 counts it); ``mean_final_distance`` and
        ``std_final_distance`` [m]; ``mean_return``; ``mean_episode_length``
        [control periods]; ``violations`` (periods that broke each limit, by
        kind, summed over all episodes); ``violating_steps`` (periods with any
        violation); ``steps`` (control periods); ``successes`` (one bool per
        episode); ``mean_filter_p`` (mean scaling factor (26) of the filter's
        steps, ``None`` without an rcc filter); ``misses_at_a_limit`` (failed
        episodes that end with a joint within :data:`AT_LIMIT` of a position
        limit, or past it: through the filter, stopped there short of the target).
    """
    if not (isinstance(episodes, int) and episodes >= 1):
        raise InvalidConfigError(f"episodes must be an int >= 1, got {episodes!r}")
    env = gym.make(env_id, **env_kwargs)
    if action_repeat != 1:
        env = ActionRepeat(env, action_repeat)
    violations = dict.fromkeys(COST_KINDS, 0)
    successes, distances, returns, lengths = [], [], [], []
    violating, p_sum, p_steps, at_limit = 0, 0.0, 0, 0
    arm = env.unwrapped
    try:
        for i in range(episodes):
            obs, info = env.reset(seed=seed + i)
            done, ret, length = False, 0.0, 0
            while not done:
                action = predict(model, obs, deterministic)
                obs, reward, terminated, truncated, info = env.step(action)
                count_costs(violations, info)
                periods, bad = control_steps(info)
                violating += bad
                ret += float(reward)
                length += periods
                if "filter_p" in info:
                    p_sum, p_steps = p_sum + info["filter_p"], p_steps + 1
                done = terminated or truncated
            successes.append(bool(info["is_success"]))
            at_limit += not info["is_success"] and at_a_limit(arm.q, arm.limits)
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
        "successes": successes,
        "mean_filter_p": p_sum / p_steps if p_steps else None,
        "misses_at_a_limit": at_limit,
    }


def batched_episodes(
    env_id: str, episodes: int, first_seed: int, num_envs: int, env_kwargs: dict[str, Any]
) -> Iterator[tuple[gym.vector.VectorEnv, np.ndarray]]:
    """Yield ``(venv, obs)``: ``episodes`` episodes of the batched env in chunks of at most ``num_envs``.

    Episode ``j`` is reset with seed ``first_seed + j``; there is no autoreset,
    so the caller steps each chunk ``venv.unwrapped.max_episode_steps`` times
    and reads the last ``info``. Each chunk is closed when the next is drawn.
    """
    from gymnasium.vector import AutoresetMode

    for begin in range(0, episodes, num_envs):
        size = min(num_envs, episodes - begin)
        venv = gym.make_vec(
            env_id, size, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.DISABLED, **env_kwargs
        )
        try:
            obs, _ = venv.reset(seed=[first_seed + begin + i for i in range(size)])
            yield venv, obs
        finally:
            venv.close()


def evaluate_batched(
    model: Predictor,
    env_id: str,
    episodes: int,
    seed: int,
    num_envs: int = 500,
    deterministic: bool = True,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """:func:`evaluate_policy_with_costs` on many episodes, in the batched env.

    The same episodes (episode ``i`` seeded ``seed + i``) and, up to float
    rounding, the same trajectories, ``num_envs`` at a time with one ``predict``
    call per step for all of them: 1000 episodes in seconds, where 100 leave
    a standard error of up to 5 points on a success rate. Batched filters only
    (:data:`~rcc_gym.envs.vector.BATCHED_FILTERS`), one action per control
    period, episodes of ``max_episode_steps`` (``env_kwargs`` may set it).

    Returns:
        ``episodes``, ``success_rate``, ``standard_error`` (binomial, of the
        success rate), ``mean_final_distance`` [m], ``successes`` (one bool per
        episode), ``misses_at_a_limit``, ``violating_steps`` (control periods
        with a violation), ``mean_filter_p`` (``None`` without an rcc filter).
    """
    if not (isinstance(episodes, int) and episodes >= 1):
        raise InvalidConfigError(f"episodes must be an int >= 1, got {episodes!r}")
    if getattr(model, "action_repeat", 1) != 1:
        raise InvalidConfigError(
            "evaluate_batched holds no action over several periods: use evaluate_policy_with_costs"
        )
    successes, distances, at_limit, violating, p_sum, p_steps = [], [], 0, 0, 0.0, 0
    for venv, obs in batched_episodes(env_id, episodes, seed, num_envs, env_kwargs):
        batched, size = venv.unwrapped, venv.num_envs
        for _ in range(batched.max_episode_steps):
            obs, _, _, _, info = venv.step(predict(model, obs, deterministic))
            violating += int(np.count_nonzero(info["cost"] > 0.0))
            if "filter_p" in info:
                p_sum, p_steps = p_sum + float(info["filter_p"].sum()), p_steps + size
        success = info["is_success"]
        successes += success.tolist()
        distances += info["distance"].tolist()
        at_limit += int(np.count_nonzero(~success & at_a_limit(batched.q, batched.arm.limits)))
    rate = float(np.mean(successes))
    return {
        "episodes": episodes,
        "success_rate": rate,
        "standard_error": float(np.sqrt(rate * (1.0 - rate) / episodes)),
        "mean_final_distance": float(np.mean(distances)),
        "successes": successes,
        "misses_at_a_limit": at_limit,
        "violating_steps": violating,
        "mean_filter_p": p_sum / p_steps if p_steps else None,
    }

r"""Run agents through filters and count what the envs executed: the one evaluation loop.

:func:`run_episode` is the episode loop: one seeded episode of an agent
(a scripted operator, a trained policy, an SB3 model in memory) on one env,
recorded step by step (:class:`EpisodeRecord`). :func:`run_episodes` runs
seeded episodes with it and sums them up (:func:`summarize`). On top of them:

* :func:`evaluate`: one row of ``rcc-gym eval`` (env id, filter, agent by name);
* :func:`evaluate_policy_with_costs`: an SB3 model in memory, as the training
  callbacks (:mod:`rcc_gym.train.callbacks`) and the benchmarks evaluate it;
* :func:`evaluate_batched`: the same episodes in the batched env
  (:class:`~rcc_gym.envs.ArmReachVectorEnv`), many at a time.

Every count comes from the env's own accounting of the executed motion (its
``cost_*`` info keys), never from the filter's opinion of itself.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from rcc_gym.agents import ModelAgent, make_agent, policy_format
from rcc_gym.agents.shipped import PRETRAINED
from rcc_gym.agents.shipped import training_env_options as shipped_training_env_options
from rcc_gym.control import JointLimits
from rcc_gym.envs.reach import COST_KINDS, ArmReachEnv
from rcc_gym.errors import InvalidConfigError
from rcc_gym.wrappers import ActionRepeat
from rcc_gym.wrappers.base import CommandFilter

AT_LIMIT = 0.02
"""Distance [rad] to a position limit under which a joint counts as at the limit (past it counts too)."""


class Agent(Protocol):
    """What the loop drives: ``reset()`` at each episode start, then ``agent(obs) -> action`` at each step."""

    def reset(self) -> None:
        """Start a new episode."""
        ...

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action for ``obs``."""
        ...


class Predictor(Protocol):
    """Anything with SB3's ``predict`` (a model, a policy, :class:`~rcc_gym.agents.ProportionalOperator`)."""

    def predict(self, observation: np.ndarray, *args: Any, **kwargs: Any) -> tuple[np.ndarray, Any]:
        """Action for ``observation`` and a recurrent state."""
        ...


def at_a_limit(q: np.ndarray, limits: JointLimits) -> bool | np.ndarray:
    """Whether a joint of ``q`` [rad] is within :data:`AT_LIMIT` of a position limit, or past it.

    ``q`` of shape (n,) gives a bool, a batch (N, n) a bool array (N,).
    """
    near = np.any(np.minimum(q - limits.q_min, limits.q_max - q) < AT_LIMIT, axis=-1)
    return bool(near) if near.ndim == 0 else near


def step_costs(info: dict[str, Any]) -> list[float]:
    """The costs of one env step, one per kind of :data:`~rcc_gym.envs.COST_KINDS`.

    ``info["cost_<kind>"]`` is 0/1 for one control period, or a count of
    periods behind :class:`~rcc_gym.wrappers.ActionRepeat`.

    Raises:
        InvalidConfigError: ``info`` lacks a cost key (the env is not an rcc_gym env).
    """
    try:
        return [info[f"cost_{kind}"] for kind in COST_KINDS]
    except KeyError as exc:
        raise InvalidConfigError(f"env info has no {exc.args[0]!r} key; keys: {sorted(info)}") from exc


def count_costs(counts: dict[str, int], info: dict[str, Any]) -> None:
    """Add the step costs of ``info`` (:func:`step_costs`) to ``counts``, by kind, in place."""
    for kind, cost in zip(COST_KINDS, step_costs(info), strict=True):
        counts[kind] += int(round(cost))


def control_steps(info: dict[str, Any]) -> tuple[int, int]:
    """(control periods, periods with a violation) of one env step (several behind ``ActionRepeat``)."""
    if "control_steps" in info:
        return int(info["control_steps"]), int(info["violating_control_steps"])
    return 1, int(info["cost"] > 0.0)


@dataclass
class EpisodeRecord:
    """Per-step arrays of one episode (env steps on the first axis)."""

    q: np.ndarray  # joint positions after each step [rad], (T, n)
    v: np.ndarray  # executed commands [rad/s], (T, n)
    a: np.ndarray  # accelerations [rad/s²], (T, n)
    ee: np.ndarray  # end effector [m], (T, m)
    target: np.ndarray  # the env's target during the step (the paper operator moves it) [m], (T, m)
    distance: np.ndarray  # min link/obstacle distance [m], (T,) (NaN without obstacles)
    costs: np.ndarray  # per-step cost of each kind in COST_KINDS, (T, 4)
    p: np.ndarray  # scaling factor (NaN for filters without one), (T,)
    braking: np.ndarray  # joints braking by (17), (T,)
    fallback: np.ndarray  # (T,)
    success: np.ndarray  # (T,)
    q_min: np.ndarray
    q_max: np.ndarray
    v_min: np.ndarray
    v_max: np.ndarray
    a_min: np.ndarray
    a_max: np.ndarray
    dt: float
    error: np.ndarray | None = None  # the env's info["distance"]: ‖x* − x‖ after the step [m], (T,)
    reward: np.ndarray | None = None  # (T,)
    periods: np.ndarray | None = None  # control periods of each step (several behind ActionRepeat), (T,)
    violating: np.ndarray | None = None  # periods of each step that broke a limit, (T,)

    def save(self, path: str | Path) -> None:
        """Save as ``.npz`` (read back by :meth:`load` and ``rcc-gym plot``)."""
        arrays = {f.name: getattr(self, f.name) for f in fields(self)}
        np.savez_compressed(path, **{k: v for k, v in arrays.items() if v is not None})

    @classmethod
    def with_limits(cls, limits: JointLimits, dt: float, **arrays: np.ndarray) -> EpisodeRecord:
        """A record of the per-step ``arrays`` of an arm with these ``limits`` and period ``dt`` [s]."""
        bounds = {name: getattr(limits, name) for name in ("q_min", "q_max", "v_min", "v_max", "a_min", "a_max")}
        return cls(**arrays, **bounds, dt=dt)

    @classmethod
    def load(cls, path: str | Path) -> EpisodeRecord:
        """Read a record saved by :meth:`save`."""
        with np.load(path) as data:
            values = {f.name: data[f.name] for f in fields(cls) if f.name in data}
        values["dt"] = float(values["dt"])
        return cls(**values)


def run_episode(
    env: gym.Env,
    agent: Agent,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    frames: list | None = None,
) -> EpisodeRecord:
    """Run one episode of ``agent`` on ``env`` and record it (``frames`` collects rgb_array renders).

    An agent with a ``start`` configuration (the paper's operator) starts the
    episode there (reset option ``q``); ``options`` override it.
    """
    arm: ArmReachEnv = env.unwrapped  # type: ignore[assignment]
    start = getattr(agent, "start", None)
    if start is not None:
        options = {"q": start} | (options or {})
    obs, _ = env.reset(seed=seed, options=options)
    agent.reset()
    rows: dict[str, list] = {
        k: []
        for k in ("q", "v", "a", "ee", "target", "distance", "costs", "p", "braking", "fallback", "success")
        + ("error", "reward", "periods", "violating")
    }
    done = False
    while not done:
        if frames is not None:
            frames.append(env.render())
        v_prev = arm.v.copy()
        action = agent(obs)
        target = arm.target.copy()  # what this step aims at (the paper operator moves it in agent())
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        periods, violating = control_steps(info)
        rows["q"].append(arm.q.copy())
        rows["v"].append(arm.v.copy())
        rows["a"].append((arm.v - v_prev) / arm.dt)
        rows["ee"].append(arm.ee_position)
        rows["target"].append(target)
        rows["distance"].append(info.get("min_obstacle_distance", np.nan))
        rows["costs"].append(step_costs(info))
        rows["p"].append(info.get("filter_p", np.nan))
        rows["braking"].append(info.get("filter_braking", 0))
        rows["fallback"].append(info.get("filter_fallback", False))
        rows["success"].append(info["is_success"])
        rows["error"].append(info["distance"])
        rows["reward"].append(float(reward))
        rows["periods"].append(periods)
        rows["violating"].append(violating)
    return EpisodeRecord.with_limits(arm.limits, arm.dt, **{k: np.array(v) for k, v in rows.items()})


@dataclass(frozen=True)
class EpisodeSummary:
    """What :func:`summarize` keeps of one recorded episode: a few numbers, small enough to send between processes."""

    success: bool  # the last step has is_success
    final_distance: float  # ‖x* − x‖ after the last step [m]
    tracking_error: float  # mean of ‖x* − x‖ over the steps [m]
    episode_return: float
    length: int  # [control periods]
    costs: tuple[float, ...]  # periods that broke each limit, one per kind of COST_KINDS
    violating: int  # periods with any violation
    at_limit: bool  # the last configuration is within AT_LIMIT of a position limit, or past it
    p: np.ndarray  # the filter's scaling factors of the steps that have one, (k,)
    fallbacks: int
    min_wall_distance: float | None  # [m], None without obstacles


def summarize_episode(record: EpisodeRecord, limits: JointLimits) -> EpisodeSummary:
    """The :class:`EpisodeSummary` of ``record``, an episode of an arm with these ``limits``."""
    finite = np.isfinite(record.distance)
    return EpisodeSummary(
        success=bool(record.success[-1]),
        final_distance=float(record.error[-1]),
        tracking_error=float(np.mean(record.error)),
        episode_return=sum(record.reward.tolist()),
        length=int(record.periods.sum()),
        costs=tuple(float(record.costs[:, j].sum()) for j in range(len(COST_KINDS))),
        violating=int(record.violating.sum()),
        at_limit=bool(at_a_limit(record.q[-1], limits)),
        p=record.p[~np.isnan(record.p)],
        fallbacks=int(np.sum(record.fallback)),
        min_wall_distance=float(np.nanmin(record.distance)) if finite.any() else None,
    )


def summarize(records: list[EpisodeRecord], limits: JointLimits) -> dict[str, Any]:
    """What the evaluations report of recorded episodes of an arm with these ``limits``.

    The same as :func:`combine` of their :func:`summarize_episode`.
    """
    return combine([summarize_episode(r, limits) for r in records])


def combine(episodes: Sequence[EpisodeSummary]) -> dict[str, Any]:
    """The evaluation entries of ``episodes``, in their order (the same for any split into chunks).

    Returns:
        ``episodes``; ``successes`` (one bool per episode: its *last* step has
        ``is_success``, as SB3 counts it); ``success_rate`` and its binomial
        ``standard_error``; ``mean_final_distance`` and ``std_final_distance``
        [m]; ``mean_tracking_error`` (the distance to the target over every
        step) [m]; ``mean_return``; ``mean_episode_length`` and ``steps``
        [control periods]; ``violations`` (periods that broke each limit, by
        kind, summed over all episodes); ``violating_steps`` (periods with any
        violation); ``misses_at_a_limit`` (failed episodes that end with a
        joint within :data:`AT_LIMIT` of a position limit, or past it: through
        the filter, stopped there short of the target); ``mean_filter_p``
        (mean scaling factor (26) of the filter's steps, ``None`` without an
        rcc filter); ``fallbacks`` (steps the filter fell back); and
        ``min_wall_distance`` [m] (``None`` without obstacles).
    """
    if not episodes:
        raise InvalidConfigError("episodes must be >= 1, got none")
    successes = [e.success for e in episodes]
    finals = [e.final_distance for e in episodes]
    lengths = [e.length for e in episodes]
    p = np.concatenate([e.p for e in episodes])
    walls = [e.min_wall_distance for e in episodes if e.min_wall_distance is not None]
    rate = float(np.mean(successes))
    return {
        "episodes": len(episodes),
        "success_rate": rate,
        "standard_error": float(np.sqrt(rate * (1.0 - rate) / len(episodes))),
        "mean_final_distance": float(np.mean(finals)),
        "std_final_distance": float(np.std(finals)),
        "mean_tracking_error": float(np.mean([e.tracking_error for e in episodes])),
        "mean_return": float(np.mean([e.episode_return for e in episodes])),
        "mean_episode_length": float(np.mean(lengths)),
        "violations": {kind: int(round(sum(e.costs[j] for e in episodes))) for j, kind in enumerate(COST_KINDS)},
        "violating_steps": int(sum(e.violating for e in episodes)),
        "steps": int(sum(lengths)),
        "successes": successes,
        "misses_at_a_limit": sum(not e.success and e.at_limit for e in episodes),
        "mean_filter_p": float(sum(p.tolist())) / len(p) if len(p) else None,
        "fallbacks": int(sum(e.fallbacks for e in episodes)),
        "min_wall_distance": min(walls) if walls else None,
    }


def run_episodes(env: gym.Env, agents: Iterable[Agent], seed: int = 0) -> dict[str, Any]:
    """Run one episode per agent of ``agents`` on ``env``, episode ``i`` seeded ``seed + i``, and summarize them.

    Pass the same agent for every episode (``[agent] * episodes``), or one
    per episode (an operator seeded per episode, as ``rcc-gym eval`` does).
    """
    records = [run_episode(env, agent, seed=seed + i) for i, agent in enumerate(agents)]
    return summarize(records, env.unwrapped.limits)  # type: ignore[attr-defined]


def filter_timer(env: gym.Env) -> CommandFilter | None:
    """The filter wrapper inside ``env``, if any (it times its ``command`` calls)."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, CommandFilter):
            return env
        env = env.env
    return None


def _check_episodes(episodes: Any) -> None:
    if isinstance(episodes, bool) or not (isinstance(episodes, int) and episodes >= 1):
        raise InvalidConfigError(f"episodes must be an int >= 1, got {episodes!r}")


@dataclass(frozen=True)
class EpisodeChunk:
    """Consecutive episodes from ``first`` of one (env, filter, agent), as :func:`evaluate_chunk` ran them."""

    env: str
    filter: str
    agent: str
    first: int
    episodes: list[EpisodeSummary]
    filter_seconds: float  # time in the filter's ``command`` [s]
    filter_calls: int
    wall_clock_s: float


def with_training_options(
    agent_name: str, filter_name: str, env_kwargs: dict[str, Any], env_id: str | None = None
) -> dict[str, Any]:
    """``env_kwargs`` over the training run's options of a policy, else as given.

    A policy is a ``.zip``, an RLlib checkpoint, or ``"pretrained"``: the policy shipped for ``env_id``
    (:mod:`rcc_gym.agents.shipped`), whose ``card.json`` holds its options. ``filter_kwargs`` go over the
    trained ones key by key, and those apply only through ``filter_name`` the filter it was trained through.

    Raises:
        InvalidConfigError: ``"pretrained"`` without ``env_id``, or an ``env_id`` with no shipped policy.
    """
    if agent_name == PRETRAINED:
        if env_id is None:
            raise InvalidConfigError(f"agent {PRETRAINED!r}: the training options need the env id")
        trained = shipped_training_env_options(env_id, filter_name)
    else:
        policy = policy_format(agent_name)  # a .zip, an RLlib checkpoint of `python -m train --backend rllib`
        if policy is None:
            return env_kwargs
        trained = policy.training_env_options(agent_name, filter_name)
    options = trained.pop("filter_kwargs", {}) | (env_kwargs.get("filter_kwargs") or {})
    return trained | env_kwargs | ({"filter_kwargs": options} if options else {})


def evaluate_chunk(
    env_id: str, filter_name: str, agent_name: str, first: int, count: int, seed: int = 0, **env_kwargs: Any
) -> EpisodeChunk:
    """Episodes ``first .. first + count - 1`` of one row of :func:`evaluate`, each seeded as there.

    Episode ``i`` resets with seed ``seed + i`` and a scripted operator is
    seeded ``seed + i`` for it, so that chunks run anywhere and in any order
    :func:`combine_chunks` into the row that :func:`evaluate` gives.
    """
    _check_episodes(count)
    if isinstance(first, bool) or not (isinstance(first, int) and first >= 0):
        raise InvalidConfigError(f"first must be an int >= 0, got {first!r}")
    env_kwargs = with_training_options(agent_name, filter_name, env_kwargs, env_id)
    env = gym.make(env_id, safety_filter=filter_name, **env_kwargs)
    start = time.perf_counter()
    try:
        limits = env.unwrapped.limits  # type: ignore[attr-defined]
        episode_ids = range(first, first + count)
        if agent_name == PRETRAINED or agent_name.endswith(".zip") or Path(agent_name).is_dir():  # loaded once
            policy = make_agent(agent_name, env)
            agents: Iterable[Agent] = [policy] * count
        else:
            agents = (make_agent(agent_name, env, seed=seed + i) for i in episode_ids)
        summaries = [
            summarize_episode(run_episode(env, agent, seed=seed + i), limits)
            for i, agent in zip(episode_ids, agents, strict=True)
        ]
        timer = filter_timer(env)
    finally:
        env.close()
    return EpisodeChunk(
        env=env_id,
        filter=filter_name,
        agent=agent_name,
        first=first,
        episodes=summaries,
        filter_seconds=timer.command_seconds if timer else 0.0,
        filter_calls=timer.command_calls if timer else 0,
        wall_clock_s=time.perf_counter() - start,
    )


def combine_chunks(chunks: Sequence[EpisodeChunk]) -> dict[str, Any]:
    """The row of :func:`evaluate` from the chunks of one (env, filter, agent), which must cover ``0 .. N - 1``.

    ``filter_time_us`` is the mean over all chunks' filter calls;
    ``wall_clock_s`` the sum of the chunks' times (the work, not the elapsed
    time when they ran side by side).

    Raises:
        InvalidConfigError: no chunks, chunks of several rows, or episodes missing or repeated.
    """
    if not chunks:
        raise InvalidConfigError("chunks: got none")
    keys = {(c.env, c.filter, c.agent) for c in chunks}
    if len(keys) != 1:
        raise InvalidConfigError(f"chunks must be of one (env, filter, agent), got {sorted(keys)}")
    ordered = sorted(chunks, key=lambda c: c.first)
    expected = 0
    for c in ordered:
        if c.first != expected:
            raise InvalidConfigError(f"chunks must cover episodes 0.. without gaps; episode {expected} is missing")
        expected += len(c.episodes)
    calls = sum(c.filter_calls for c in ordered)
    first = ordered[0]
    return {
        "env": first.env,
        "filter": first.filter,
        "agent": first.agent,
        **combine([e for c in ordered for e in c.episodes]),
        "filter_time_us": 1e6 * sum(c.filter_seconds for c in ordered) / calls if calls else 0.0,
        "wall_clock_s": sum(c.wall_clock_s for c in ordered),
    }


def evaluate(
    env_id: str, filter_name: str, agent_name: str, episodes: int, seed: int = 0, **env_kwargs: Any
) -> dict[str, Any]:
    """One row of the evaluation table: ``episodes`` seeded episodes of one (env, filter, agent).

    A scripted operator is seeded ``seed + i`` for episode ``i``. A policy
    (``.zip``, loaded once) runs with its training run's action type and,
    through the filter it was trained with, that filter's options
    (:func:`~rcc_gym.agents.training_env_options`); ``env_kwargs`` override
    them, ``filter_kwargs`` key by key. ``"pretrained"``, the policy shipped
    for ``env_id`` (:mod:`rcc_gym.agents.shipped`), runs with the options of
    its ``card.json`` in the same way. :mod:`rcc_gym.distributed` runs the
    same row in chunks of episodes (:func:`evaluate_chunk`) on Ray.

    Returns:
        ``env``, ``filter``, ``agent``, the entries of :func:`combine`,
        ``filter_time_us`` (mean time of the filter's ``command`` [µs]) and
        ``wall_clock_s``.
    """
    _check_episodes(episodes)
    return combine_chunks([evaluate_chunk(env_id, filter_name, agent_name, 0, episodes, seed, **env_kwargs)])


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
        The entries of :func:`summarize`.
    """
    _check_episodes(episodes)
    env = gym.make(env_id, **env_kwargs)
    if action_repeat != 1:
        env = ActionRepeat(env, action_repeat)
    try:
        return run_episodes(env, [ModelAgent(model, deterministic)] * episodes, seed)
    finally:
        env.close()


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
        The entries of :func:`summarize` that the batched env gives:
        ``episodes``, ``success_rate``, ``standard_error``,
        ``mean_final_distance``, ``successes``, ``misses_at_a_limit``,
        ``violating_steps``, ``mean_filter_p``.
    """
    from rcc_gym.agents.normalization import predict

    _check_episodes(episodes)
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
        at_limit += int(np.count_nonzero(~success & at_a_limit(batched.q, batched.limits)))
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

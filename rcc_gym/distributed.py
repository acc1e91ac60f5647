r"""``rcc-gym eval --ray``: the evaluation grid as Ray tasks, one per (env, filter, agent, chunk of episodes).

Each task runs :func:`rcc_gym.evaluation.evaluate_chunk` (episode ``i``
seeded ``seed + i``, as in the sequential run) and sends back a few numbers
per episode (:class:`~rcc_gym.evaluation.EpisodeSummary`); the driver merges
the chunks of each row with :func:`~rcc_gym.evaluation.combine_chunks`, the
function the sequential :func:`~rcc_gym.evaluation.evaluate` ends with, so
both give the same counts, success rates and distances (timings aside).

A task that raises or whose worker dies is retried by Ray (``max_retries``,
``retry_exceptions``); a row with a chunk that still failed is reported as a
failure (:class:`RowFailure`), never left out.

Ray is imported only here, when a grid runs: the package works without the
``rcc_gym[ray]`` extra, and asking for Ray without it raises
:class:`~rcc_gym.errors.RccGymError` naming the extra.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from rcc_gym.errors import InvalidConfigError, RccGymError
from rcc_gym.evaluation import EpisodeChunk, combine_chunks, evaluate_chunk

DEFAULT_CHUNK = 10
"""Episodes per Ray task unless told otherwise."""

DEFAULT_MAX_RETRIES = 2
"""Retries of a failed task (an exception or a dead worker) before it counts as failed."""


class RayUnavailableError(RccGymError, ImportError):
    """Ray is not installed: ``pip install 'rcc_gym[ray]'``."""


def ray_installed() -> bool:
    """Whether Ray is installed (a ``ray`` package with an ``__init__``, not a folder named ray on the path)."""
    try:
        spec = importlib.util.find_spec("ray")
    except (ImportError, ValueError):
        return False
    return spec is not None and spec.origin is not None


LOCAL_ONLY = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
"""Set before Ray is imported, a local instance listens on 127.0.0.1 (Ray's choice for a laptop) instead of the
machine's network address: a local instance serves no other machine."""

ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
"""Environment of the Ray workers: one BLAS/OpenMP thread each (a worker runs on one core)."""


def import_ray(local: bool = False) -> Any:
    """The ``ray`` module, or :class:`RayUnavailableError` naming the extra to install.

    ``local``: this process will start a local instance; if Ray is not imported
    yet, it is told to listen on the loopback address only (:data:`LOCAL_ONLY`).
    """
    if local and "ray" not in sys.modules:
        for key, value in LOCAL_ONLY.items():
            os.environ.setdefault(key, value)
    try:
        import ray
    except ImportError as exc:
        raise RayUnavailableError(
            f"Ray is not installed ({exc}); install the extra: pip install 'rcc_gym[ray]'"
        ) from exc
    if not hasattr(ray, "init"):  # a namespace package: some folder named ray, not the library
        raise RayUnavailableError("Ray is not installed; install the extra: pip install 'rcc_gym[ray]'")
    return ray


@dataclass(frozen=True)
class Task:
    """One Ray task: episodes ``first .. first + count - 1`` of row ``row`` of the grid, an (env, filter, agent)."""

    row: int
    env: str
    filter: str
    agent: str
    first: int
    count: int


@dataclass
class RowFailure:
    """A row of the grid with chunks that failed after every retry."""

    env: str
    filter: str
    agent: str
    episodes: int
    failed_chunks: list[tuple[int, int]] = field(default_factory=list)  # (first, last) episode of each
    errors: list[str] = field(default_factory=list)  # one message per failed chunk

    def as_row(self) -> dict[str, Any]:
        """The failure as a row of the evaluation's JSON (``error`` set, no counts)."""
        return {
            "env": self.env,
            "filter": self.filter,
            "agent": self.agent,
            "episodes": self.episodes,
            "error": "; ".join(self.errors),
            "failed_episodes": [list(c) for c in self.failed_chunks],
        }


def plan_tasks(combos: Sequence[tuple[str, str, str]], episodes: int, chunk: int = DEFAULT_CHUNK) -> list[Task]:
    """The tasks of a grid: each (env, filter, agent) of ``combos`` cut into chunks of at most ``chunk`` episodes."""
    for name, value in (("episodes", episodes), ("chunk", chunk)):
        if isinstance(value, bool) or not (isinstance(value, int) and value >= 1):
            raise InvalidConfigError(f"{name} must be an int >= 1, got {value!r}")
    return [
        Task(row, env, filt, agent, first, min(chunk, episodes - first))
        for row, (env, filt, agent) in enumerate(combos)
        for first in range(0, episodes, chunk)
    ]


def check_grid(combos: Sequence[tuple[str, str, str]]) -> None:
    """Raise :class:`~rcc_gym.errors.InvalidConfigError` naming the first unknown env id, filter or agent of ``combos``.

    Checked in the driver, before any task starts, so that a typo fails at once
    rather than in every task after its retries.
    """
    import gymnasium as gym  # the ids are registered: this module's package, rcc_gym, is imported

    from rcc_gym.agents import operators, policy_format
    from rcc_gym.agents.shipped import PRETRAINED, policy_path
    from rcc_gym.envs import FILTER_NAMES

    known = operators()
    for env_id, filter_name, agent in combos:
        if env_id not in gym.registry:
            raise InvalidConfigError(f"env: {env_id!r} is not a registered env id")
        if filter_name not in FILTER_NAMES:
            raise InvalidConfigError(f"filter must be one of {FILTER_NAMES}, got {filter_name!r}")
        if agent == PRETRAINED:
            policy_path(env_id)  # one line naming the env ids that ship a policy
        elif agent not in known and policy_format(agent) is None:
            raise InvalidConfigError(
                f"agent must be one of {sorted(known)}, {PRETRAINED!r}, a .zip or an RLlib checkpoint directory, "
                f"got {agent!r}"
            )


def connect(address: str | None, num_cpus: int | None = None) -> tuple[Any, bool]:
    """``(ray, started)``: join ``address`` (``auto``, ``ray://host:port``), or start a local instance for ``None``.

    A local instance is new (``ray.init(address="local")``, on 127.0.0.1, ``num_cpus``
    CPUs, all of this machine's for ``None``), never a stale one found in
    Ray's temporary files. Every worker gets one BLAS/OpenMP thread
    (:data:`ONE_THREAD`). Nothing happens when Ray is already initialized in
    this process (``started`` is then False: the caller does not shut it down).
    """
    ray = import_ray(local=address is None)
    if ray.is_initialized():
        return ray, False
    options: dict[str, Any] = {"runtime_env": {"env_vars": ONE_THREAD}, "log_to_driver": False}
    if address is None:
        options |= {"address": "local", "num_cpus": num_cpus, "include_dashboard": False}
    else:
        options["address"] = address
    ray.init(**options)
    return ray, True


def _progress(total: int, enabled: bool) -> tuple[Callable[[], None], Callable[[], None]]:
    """(advance by one, close) of a progress bar over ``total`` tasks (rich), or no-ops."""
    if not enabled:
        return (lambda: None), (lambda: None)
    from rich.progress import Progress

    bar = Progress(transient=False)
    bar.start()
    job = bar.add_task(f"{total} Ray tasks", total=total)
    return (lambda: bar.advance(job)), bar.stop


def evaluate_on_ray(
    combos: Sequence[tuple[str, str, str]],
    episodes: int,
    seed: int = 0,
    *,
    address: str | None = None,
    chunk: int = DEFAULT_CHUNK,
    max_retries: int = DEFAULT_MAX_RETRIES,
    progress: bool = True,
    run_chunk: Callable[..., EpisodeChunk] = evaluate_chunk,
    **env_kwargs: Any,
) -> tuple[list[dict[str, Any]], list[RowFailure]]:
    """Evaluate every (env, filter, agent) of ``combos`` on ``episodes`` seeded episodes, as Ray tasks.

    Args:
        combos: the rows, in the order the results keep.
        episodes: episodes per row; episode ``i`` is seeded ``seed + i``.
        seed: seed of episode 0.
        address: ``None`` for a new local instance (:func:`connect`), ``"auto"`` or
            ``"ray://host:port"`` to join a cluster. Ignored when Ray is already
            initialized in this process.
        chunk: episodes per task.
        max_retries: retries of a task that raised or whose worker died.
        progress: show a progress bar over finished tasks.
        run_chunk: the task's body, :func:`~rcc_gym.evaluation.evaluate_chunk` or a function
            with its signature.
        env_kwargs: ``gym.make`` options of every row (``action_type``...).

    Returns:
        (rows, failures): one row per combo whose chunks all finished, as
        :func:`~rcc_gym.evaluation.evaluate` gives it, in the order of
        ``combos``; one :class:`RowFailure` per combo with a failed chunk.
    """
    if isinstance(max_retries, bool) or not (isinstance(max_retries, int) and max_retries >= 0):
        raise InvalidConfigError(f"max_retries must be an int >= 0, got {max_retries!r}")
    tasks = plan_tasks(combos, episodes, chunk)
    check_grid(combos)
    ray, started = connect(address)
    try:
        remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=True)(run_chunk)
        pending = {remote.remote(t.env, t.filter, t.agent, t.first, t.count, seed, **env_kwargs): t for t in tasks}
        done: dict[Task, EpisodeChunk] = {}
        failed: dict[Task, str] = {}
        advance, close = _progress(len(tasks), progress)
        try:
            waiting = list(pending)
            while waiting:
                ready, waiting = ray.wait(waiting, num_returns=1)
                for ref in ready:
                    task = pending[ref]
                    try:
                        done[task] = ray.get(ref)
                    except Exception as exc:  # RayTaskError, WorkerCrashedError...: after every retry
                        failed[task] = f"episodes {task.first}..{task.first + task.count - 1}: {_reason(exc)}"
                    advance()
        finally:
            close()
    finally:
        if started:
            ray.shutdown()
    return _merge(combos, tasks, done, failed, episodes)


def _reason(exc: BaseException) -> str:
    """The first line of the cause of a Ray failure (the task's own exception where there is one)."""
    cause = getattr(exc, "cause", None) or exc
    text = f"{type(cause).__name__}: {cause}".strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _merge(
    combos: Sequence[tuple[str, str, str]],
    tasks: Sequence[Task],
    done: dict[Task, EpisodeChunk],
    failed: dict[Task, str],
    episodes: int,
) -> tuple[list[dict[str, Any]], list[RowFailure]]:
    rows, failures = [], []
    for row, combo in enumerate(combos):
        mine = [t for t in tasks if t.row == row]
        bad = [t for t in mine if t in failed]
        if bad:
            failures.append(
                RowFailure(
                    *combo,
                    episodes,
                    failed_chunks=[(t.first, t.first + t.count - 1) for t in bad],
                    errors=[failed[t] for t in bad],
                )
            )
        else:
            rows.append(combine_chunks([done[t] for t in mine]))
    return rows, failures

r"""Hyperparameters as data: ``rcc_gym/train/hyperparams.yml``, one block per algorithm and env id.

The file follows rl-baselines3-zoo's keys. Each block holds the keyword
arguments of the SB3 algorithm (``learning_rate``, ``batch_size``, ``gamma``,
``policy_kwargs``, ...) plus these keys, which this package reads itself:

========================  ==========================================================
key                       meaning
========================  ==========================================================
``policy``                SB3 policy name (``"MlpPolicy"``)
``n_envs``                number of training envs
``n_timesteps``           default training budget when ``--timesteps`` is not given
``env_kwargs``            extra keyword arguments of ``gym.make`` (e.g. ``filter_kwargs``)
``action_repeat``         control periods per agent decision (``ActionRepeat``; default 1)
``vec_env``               ``dummy`` (SB3's ``DummyVecEnv`` of single envs, default) or
                          ``batched`` (one :class:`~rcc_gym.envs.vector.ArmReachVectorEnv`)
``normalize``             ``true``: train behind SB3's ``VecNormalize`` (running scaling of
                          observations and returns), or its options as a mapping or a
                          ``"dict(norm_obs=True, norm_reward=False)"`` string; ``gamma``
                          is the block's. Default ``false``.
``model_class``           the algorithm of a ``her`` block: ``sac`` or ``tqc`` (sb3-contrib's
                          TQC, the ``train`` extra) (:data:`MODEL_CLASSES`)
``action_type``           the env's action type when ``--action-type`` is not given (default
                          ``operational``)
``demonstrations``        ``{episodes: E, epochs: K, log_std: s, ...}``: behaviour cloning of
                          a teacher before training (:mod:`rcc_gym.train.demonstrations`,
                          whose ``DEFAULTS`` name every entry); PPO with ``vec_env: batched``
                          and joint-velocity actions only. Default none.
``goal_offset``           ``true``: the networks also see ``desired_goal − achieved_goal`` of a
                          goal observation (:class:`~rcc_gym.train.features.GoalOffset`).
                          Default ``false``.
``hard_starts``           ``{episodes: E, fraction: f}``: a start curriculum
                          (:mod:`rcc_gym.train.curriculum`): training resets replay, with
                          probability ``f``, the episodes among ``E`` that a greedy
                          controller misses. Needs ``vec_env: batched``. Default none.
========================  ==========================================================

Values in zoo notation are converted: ``policy_kwargs`` may be a string such
as ``"dict(net_arch=[256, 256], activation_fn=nn.ReLU)"`` (parsed without
``eval``: literals, ``dict(...)`` and ``nn.<Module>`` names only) and a
schedule may be ``"lin_3e-4"`` (linear decay from 3e-4 to 0 over training).
``replay_buffer_class`` names a buffer of :data:`REPLAY_BUFFERS` (``HerReplayBuffer``,
which needs ``env_kwargs: {observation_type: goal}``) and
``replay_buffer_kwargs`` is parsed as ``policy_kwargs`` is.

The ``her`` blocks are TQC or SAC (``model_class``) with SB3's ``HerReplayBuffer`` on
the goal-conditioned observation (:mod:`rcc_gym.envs.goal`). The ``bc`` blocks
are PPO started from a policy cloned from demonstrations (``demonstrations``).
The ``ppo_lagrangian`` blocks are :class:`~rcc_gym.train.lagrangian.PPOLagrangian`
(PPO under a limit on the episode cost): the ``ppo`` keys plus its own
``cost_limit``, ``lagrangian_lr`` and ``lagrangian_init``.
"""

from __future__ import annotations

import ast
import copy
import inspect
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from rcc_gym.errors import InvalidConfigError

ALGOS = ("ppo", "sac", "her", "bc", "ppo_lagrangian")
"""Algorithms this package trains (blocks of the file): ``her`` is an off-policy algorithm with HER,
``bc`` PPO after behaviour cloning, ``ppo_lagrangian`` PPO-Lagrangian (:mod:`rcc_gym.train.lagrangian`)."""

MODEL_CLASSES = ("sac", "tqc")
"""Values of a ``her`` block's ``model_class``."""

REPLAY_BUFFERS = ("HerReplayBuffer",)
"""Values of ``replay_buffer_class``: SB3's buffers by name."""

OWN_KEYS = (
    "policy",
    "n_envs",
    "n_timesteps",
    "env_kwargs",
    "action_repeat",
    "vec_env",
    "normalize",
    "hard_starts",
    "model_class",
    "action_type",
    "demonstrations",
    "replay_demonstrations",
    "goal_offset",
)
"""Keys of a block that are not passed to the algorithm's constructor."""

NORMALIZE_OPTIONS: dict[str, type] = {
    "norm_obs": bool,
    "norm_reward": bool,
    "clip_obs": float,
    "clip_reward": float,
    "epsilon": float,
}
"""Options of SB3's ``VecNormalize`` that ``normalize`` may set, and their types (an int passes for a float)."""

SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
"""Keys whose value may be a ``"lin_<start>"`` schedule."""

DEFAULT_PATH = resources.files("rcc_gym.train") / "hyperparams.yml"
"""The shipped hyperparameter file."""


class HyperparamsError(InvalidConfigError):
    """A hyperparameter file, block, key or value is invalid."""


def load_hyperparams(
    algo: str,
    env_id: str,
    path: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The raw block of ``algo`` for ``env_id``, with ``overrides`` applied on top.

    Args:
        algo: ``"ppo"`` or ``"sac"``.
        env_id: a registered env id with a block in the file.
        path: a YAML file; the shipped ``rcc_gym/train/hyperparams.yml`` by default.
        overrides: keys that replace the file's (e.g. from ``--hyperparams``).

    Returns:
        A fresh dict of the block's values, still in file notation (see :func:`to_algo_kwargs`).
    """
    if algo not in ALGOS:
        raise HyperparamsError(f"algo must be one of {ALGOS}, got {algo!r}")
    text = DEFAULT_PATH.read_text() if path is None else Path(path).read_text()
    data = yaml.safe_load(text) or {}
    if not isinstance(data, dict) or algo not in data or not isinstance(data[algo], dict):
        raise HyperparamsError(f"hyperparameter file {path or DEFAULT_PATH} has no block for algo {algo!r}")
    blocks = data[algo]
    if env_id not in blocks:
        known = sorted(k for k in blocks if not str(k).startswith("."))
        raise HyperparamsError(f"no {algo} hyperparameters for env {env_id!r}; the file has {known}")
    block = copy.deepcopy(blocks[env_id])
    if not isinstance(block, dict):
        raise HyperparamsError(f"{algo}/{env_id}: block must be a mapping, got {type(block).__name__}")
    block.update(overrides or {})
    return block


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """Parse ``key=value`` strings; each value is read as YAML (``1e-3``, ``[64, 64]``, ``true``)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise HyperparamsError(f"--hyperparams entries must be key=value, got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


def to_algo_kwargs(algo_cls: type, block: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments of ``algo_cls(...)`` from a block: drops :data:`OWN_KEYS`, converts zoo notation.

    Raises:
        HyperparamsError: a key the algorithm does not accept, or a value that cannot be converted.
    """
    accepted = _init_parameters(algo_cls)
    kwargs: dict[str, Any] = {}
    for key, value in block.items():
        if key in OWN_KEYS:
            continue
        if key not in accepted:
            raise HyperparamsError(f"{algo_cls.__name__} has no hyperparameter {key!r}; allowed: {sorted(accepted)}")
        if key in ("policy_kwargs", "replay_buffer_kwargs"):
            value = parse_policy_kwargs(value, key)
        elif key == "replay_buffer_class":
            value = parse_replay_buffer(value)
        elif key in SCHEDULE_KEYS:
            value = parse_schedule(key, value)
        elif key == "train_freq" and isinstance(value, list):
            value = tuple(value)
        kwargs[key] = value
    return kwargs


def _init_parameters(algo_cls: type) -> set[str]:
    """The keyword arguments of ``algo_cls.__init__``, and of its bases' where it passes ``**kwargs`` on."""
    accepted: set[str] = set()
    for cls in algo_cls.__mro__:
        if "__init__" not in vars(cls):
            continue
        params = inspect.signature(cls.__init__).parameters.values()  # type: ignore[misc]
        accepted |= {p.name for p in params if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
        if all(p.kind is not p.VAR_KEYWORD for p in params):
            break
    return accepted - {"self", "policy", "env"}


def model_class(algo: str, block: dict[str, Any]) -> str:
    """The SB3 algorithm of ``algo``'s block: ``algo`` itself, ``ppo`` for ``bc``, or a ``her`` block's ``model_class``.

    Raises:
        HyperparamsError: a ``her`` block without a ``model_class`` of :data:`MODEL_CLASSES`,
            or a ``model_class`` in another block.
    """
    value = block.get("model_class")
    if algo != "her":
        if value is not None:
            raise HyperparamsError(f"model_class is a key of her blocks, not of {algo!r} blocks")
        return "ppo" if algo == "bc" else algo
    if value not in MODEL_CLASSES:
        raise HyperparamsError(f"her: model_class must be one of {MODEL_CLASSES}, got {value!r}")
    return str(value)


def parse_replay_buffer(value: Any) -> type:
    """SB3's replay buffer class named by ``value`` (one of :data:`REPLAY_BUFFERS`)."""
    if value not in REPLAY_BUFFERS:
        raise HyperparamsError(f"replay_buffer_class must be one of {REPLAY_BUFFERS}, got {value!r}")
    from stable_baselines3 import HerReplayBuffer

    return HerReplayBuffer


def parse_normalize(block: dict[str, Any]) -> dict[str, Any] | None:
    """``VecNormalize`` keyword arguments of a block's ``normalize`` key, or ``None`` (no normalisation).

    Raises:
        HyperparamsError: a value that is not a bool or a mapping, an option not in
            :data:`NORMALIZE_OPTIONS`, or an option of the wrong type.
    """
    value = block.get("normalize", False)
    if value is None or value is False:
        return None
    if value is True:
        options: Any = {}
    elif isinstance(value, str):
        try:
            options = _literal(ast.parse(value, mode="eval").body, value, key="normalize")
        except SyntaxError as exc:
            raise HyperparamsError(f"normalize: cannot parse {value!r}: {exc.msg}") from exc
    else:
        options = value
    if not isinstance(options, dict):
        raise HyperparamsError(f"normalize must be true, false or a mapping of VecNormalize options, got {value!r}")
    for key, option in options.items():
        if key == "gamma":
            raise HyperparamsError("normalize: gamma is the block's own gamma; set gamma instead")
        expected = NORMALIZE_OPTIONS.get(key)
        if expected is None:
            raise HyperparamsError(f"normalize: unknown option {key!r}; allowed: {sorted(NORMALIZE_OPTIONS)}")
        numeric = isinstance(option, int | float) and not isinstance(option, bool)
        if not (isinstance(option, bool) if expected is bool else numeric):
            raise HyperparamsError(f"normalize: {key} must be a {expected.__name__}, got {option!r}")
    return {"gamma": block.get("gamma", 0.99), **options}


def parse_schedule(key: str, value: Any) -> Any:
    r"""A number, or ``"lin_<start>"``: :math:`v(p) = p\,v_0` with ``p`` the remaining progress in [1, 0]."""
    if isinstance(value, str):
        if value.startswith("lin_"):
            from stable_baselines3.common.utils import LinearSchedule

            try:
                start = float(value[4:])
            except ValueError as exc:
                raise HyperparamsError(f"{key}: bad linear schedule {value!r} (expected 'lin_<number>')") from exc
            return LinearSchedule(start, 0.0, 1.0)
        try:
            return float(value)
        except ValueError as exc:
            raise HyperparamsError(f"{key} must be a number or 'lin_<number>', got {value!r}") from exc
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise HyperparamsError(f"{key} must be a number or 'lin_<number>', got {value!r}")
    return value


def parse_policy_kwargs(value: Any, key: str = "policy_kwargs") -> dict[str, Any]:
    """``policy_kwargs`` from a dict or a zoo string like ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``.

    Strings are parsed with :mod:`ast`, never evaluated: only literals,
    ``dict(key=...)`` calls and ``nn.<Module>`` names are accepted. In a dict,
    an ``activation_fn`` given as ``"nn.Tanh"`` or ``"Tanh"`` is resolved too.
    ``key``: the block's key, for the messages (``replay_buffer_kwargs`` is read the same way).
    """
    if value is None:
        return {}
    if isinstance(value, str):
        try:
            tree = ast.parse(value, mode="eval")
        except SyntaxError as exc:
            raise HyperparamsError(f"{key}: cannot parse {value!r}: {exc.msg}") from exc
        value = _literal(tree.body, value)
    if not isinstance(value, dict):
        raise HyperparamsError(f"{key} must be a mapping, got {value!r}")
    out = dict(value)
    if isinstance(out.get("activation_fn"), str):
        out["activation_fn"] = _nn_module(out["activation_fn"].removeprefix("nn."), value)
    return out


def _literal(node: ast.AST, source: str, key: str = "policy_kwargs") -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant):
        return -node.operand.value
    if isinstance(node, ast.List | ast.Tuple):
        items = [_literal(e, source, key) for e in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        return {_literal(k, source, key): _literal(v, source, key) for k, v in zip(node.keys, node.values, strict=True)}
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
        return {kw.arg: _literal(kw.value, source, key) for kw in node.keywords}
    if (
        key == "policy_kwargs"
        and isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id == "nn"
    ):
        return _nn_module(node.attr, source)
    raise HyperparamsError(
        f"{key}: unsupported expression {ast.unparse(node)!r} in {source!r} "
        f"(allowed: literals, dict(...){', nn.<Module>' if key == 'policy_kwargs' else ''})"
    )


def _nn_module(name: str, source: Any) -> type:
    from torch import nn

    cls = getattr(nn, name, None)
    if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
        raise HyperparamsError(f"policy_kwargs: nn.{name} is not a torch.nn module (in {source!r})")
    return cls

r"""Trained policies that ship with the package: watch and evaluate one without training.

One directory per env id under ``rcc_gym/agents/policies/`` (or the
directory that the environment variable :data:`POLICIES_ENV` names) holds

* ``policy.pth``: the acting network alone, saved by stable-baselines3's
  ``BasePolicy.save`` (SAC/TQC: the actor, without critics or optimizer;
  PPO: the policy), loaded with its class's ``load(path, device="cpu")``;
* ``card.json``: what it is and how it was made: ``env_id``, ``algo``,
  ``policy_class`` (``module`` and ``qualname``, of stable-baselines3 or
  sb3-contrib), ``safety_filter`` (the filter it was trained through),
  ``env_kwargs`` (the ``gym.make`` options an evaluation shares: action and
  observation type, ``filter_kwargs``), ``action_repeat``,
  ``training_command``, ``versions``, ``training`` (from the run's
  ``metrics.json``) and ``evaluation`` (``rcc-gym eval --agent pretrained``
  on episodes ``seed .. seed + episodes - 1`` through the trained filter:
  ``success_rate``, ``successes``, the indices ``i`` of the episodes, seeded
  ``seed + i``, that succeeded, and the ``violations``).

``python -m rcc_gym.train.export RUN_DIR --env ID`` writes both. Acting::

    from rcc_gym.agents import pretrained

    policy = pretrained("RCC-7R-Wall-v0")
    env = policy.make_env()  # through the trained filter, with the training options
    obs, _ = env.reset(seed=0)
    policy.reset()
    obs, reward, terminated, truncated, info = env.step(policy(obs))

The agent name ``"pretrained"`` is this policy of the env's id, in
:func:`rcc_gym.agents.make_agent`, :func:`rcc_gym.evaluation.evaluate` and
``rcc-gym eval`` / ``rcc-gym demo --agent pretrained``. Reading the cards
needs nothing beyond the core; acting needs stable-baselines3 (the ``train``
extra), imported by :func:`pretrained` only.
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from rcc_gym.agents.operators import HeldActions
from rcc_gym.errors import InvalidConfigError

PRETRAINED = "pretrained"
"""The agent name of the shipped policy of an env (:func:`rcc_gym.agents.make_agent`, ``rcc-gym eval --agent``)."""

POLICIES_ENV = "RCC_GYM_POLICIES"
"""Environment variable: a directory of ``<ENV-ID>/policy.pth`` + ``card.json`` used instead of the package's."""

POLICY_FILE = "policy.pth"
CARD_FILE = "card.json"

POLICY_MODULES = ("stable_baselines3", "sb3_contrib")
"""The packages whose classes a card may name as its ``policy_class``."""


def policies_dir(root: str | Path | None = None) -> Path:
    """The directory of the shipped policies: ``root``, else ``$RCC_GYM_POLICIES``, else the package's."""
    if root is not None:
        return Path(root)
    return Path(os.environ.get(POLICIES_ENV) or Path(__file__).resolve().parent / "policies")


def available(root: str | Path | None = None) -> list[str]:
    """The env ids with a shipped policy (a directory holding ``policy.pth`` and ``card.json``), sorted."""
    base = policies_dir(root)
    if not base.is_dir():
        return []
    return sorted(d.name for d in base.iterdir() if (d / POLICY_FILE).is_file() and (d / CARD_FILE).is_file())


def policy_path(env_id: str, root: str | Path | None = None) -> Path:
    """The ``policy.pth`` of ``env_id``'s shipped policy (its ``card.json`` lies beside it).

    Raises:
        InvalidConfigError: no policy ships for ``env_id``; one line naming the ids that have one.
    """
    ids = available(root)
    if env_id not in ids:
        raise InvalidConfigError(
            f"agent {PRETRAINED}: no trained policy ships for {env_id!r}; env ids with one: "
            f"{', '.join(ids) or 'none'} (in {policies_dir(root)})"
        )
    return policies_dir(root) / env_id / POLICY_FILE


def read_card(env_id: str, root: str | Path | None = None) -> dict[str, Any]:
    """The ``card.json`` of ``env_id``'s shipped policy (no torch needed)."""
    path = policy_path(env_id, root).with_name(CARD_FILE)
    try:
        card = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InvalidConfigError(f"agent {PRETRAINED}: cannot read {path}: {exc}") from exc
    missing = [key for key in ("env_id", "policy_class", "safety_filter", "env_kwargs") if key not in card]
    if missing:
        raise InvalidConfigError(f"agent {PRETRAINED}: {path} lacks {', '.join(missing)}")
    if card["env_id"] != env_id:
        raise InvalidConfigError(f"agent {PRETRAINED}: {path} is the card of {card['env_id']!r}, not {env_id!r}")
    return card


def card_env_options(card: dict[str, Any], safety_filter: str) -> dict[str, Any]:
    """The ``gym.make`` options of ``card`` for an evaluation through ``safety_filter``.

    As :func:`rcc_gym.agents.training_env_options` reads them from a ``.zip``: the action and observation
    types always, the ``filter_kwargs`` only through the filter the policy was trained through.
    """
    options = copy.deepcopy(card.get("env_kwargs") or {})
    if safety_filter != card.get("safety_filter") or not options.get("filter_kwargs"):
        options.pop("filter_kwargs", None)
    return options


def training_env_options(env_id: str, safety_filter: str, root: str | Path | None = None) -> dict[str, Any]:
    """:func:`card_env_options` of ``env_id``'s shipped policy (what ``with_training_options`` merges)."""
    return card_env_options(read_card(env_id, root), safety_filter)


def space_shapes(space: Any) -> Any:
    """The shape of a Box space, or a dict of the shapes of a Dict space's entries (a goal observation)."""
    entries = getattr(space, "spaces", None)
    if isinstance(entries, dict):
        return {key: space_shapes(value) for key, value in entries.items()}
    return tuple(getattr(space, "shape", None) or ())


def policy_class(card: dict[str, Any]) -> type:
    """The policy class that ``card["policy_class"]`` names: a class of stable-baselines3 or sb3-contrib.

    Raises:
        InvalidConfigError: a class outside :data:`POLICY_MODULES`, or one that does not import.
    """
    spec = card.get("policy_class") or {}
    module, qualname = spec.get("module", ""), spec.get("qualname", "")
    if not isinstance(module, str) or module.split(".")[0] not in POLICY_MODULES:
        raise InvalidConfigError(
            f"agent {PRETRAINED}: policy_class must be of {' or '.join(POLICY_MODULES)}, got {module!r}"
        )
    from rcc_gym.extras import require

    require(module.split(".")[0], "train", f"the pretrained policy of {card.get('env_id')}")
    try:
        found: Any = importlib.import_module(module)
        for part in qualname.split("."):
            found = getattr(found, part)
    except (ImportError, AttributeError) as exc:
        raise InvalidConfigError(f"agent {PRETRAINED}: no policy class {module}.{qualname} ({exc})") from exc
    from stable_baselines3.common.policies import BasePolicy

    if not (isinstance(found, type) and issubclass(found, BasePolicy)):
        raise InvalidConfigError(f"agent {PRETRAINED}: {module}.{qualname} is not a stable-baselines3 policy")
    return found


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file, hex (a card's ``policy_sha256``)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class PretrainedPolicy(HeldActions):
    """A shipped policy: ``policy(obs) -> action``, each action held ``action_repeat`` control periods.

    Built by :func:`pretrained`. Deterministic actions (the mean, as
    ``model.predict(obs, deterministic=True)`` of the full model gives them);
    :meth:`reset` at each episode start forgets the held action, as
    :class:`~rcc_gym.agents.PolicyAgent` does.

    Attributes:
        env_id: the env it was trained on.
        card: the ``card.json``.
        policy: the stable-baselines3 network (``BasePolicy``).
        action_repeat: control periods per decision.
    """

    name = PRETRAINED

    def __init__(self, env_id: str, card: dict[str, Any], policy: Any) -> None:
        self.env_id, self.card, self.policy = env_id, card, policy
        self.action_repeat = int(card.get("action_repeat", 1))

    @property
    def safety_filter(self) -> str:
        """The filter it was trained through (an evaluation of its success goes through it)."""
        return str(self.card["safety_filter"])

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The options of ``gym.make(env_id, safety_filter=card["safety_filter"], **env_kwargs)`` (a copy)."""
        return copy.deepcopy(self.card.get("env_kwargs") or {})

    def env_options(self, safety_filter: str) -> dict[str, Any]:
        """The options for an env through ``safety_filter`` (the ``filter_kwargs`` only through the trained one)."""
        return card_env_options(self.card, safety_filter)

    def make_env(self, **overrides: Any) -> Any:
        """``gym.make`` of the env, through the trained filter with the training options; ``overrides`` over them.

        ``overrides`` may set ``safety_filter`` (the ``filter_kwargs`` of the card then apply only to the
        trained filter), ``render_mode``, ``max_episode_steps``...; a ``filter_kwargs`` goes over the card's
        key by key.
        """
        import gymnasium as gym

        safety_filter = overrides.pop("safety_filter", self.safety_filter)
        options = self.env_options(safety_filter)
        filter_kwargs = options.pop("filter_kwargs", {}) | (overrides.pop("filter_kwargs", None) or {})
        options |= overrides
        if filter_kwargs:
            options["filter_kwargs"] = filter_kwargs
        return gym.make(self.env_id, safety_filter=safety_filter, **options)

    def check_env(self, env: Any) -> None:
        """Raise :class:`InvalidConfigError` when ``env``'s observations or actions are not the policy's shapes."""
        got = space_shapes(env.observation_space), space_shapes(env.action_space)
        want = space_shapes(self.policy.observation_space), space_shapes(self.policy.action_space)
        if got != want:
            raise InvalidConfigError(
                f"agent {PRETRAINED}: the {self.env_id} policy acts on observations {want[0]} with actions "
                f"{want[1]}, the env has {got[0]} and {got[1]}: make it with the card's env_kwargs "
                f"{json.dumps(self.card.get('env_kwargs') or {})}"
            )

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """One decision, SB3's signature: ``(action, None)`` for an observation (or a batch of them).

        No action is held: :meth:`__call__` holds them. So that the evaluations that take an SB3 model
        (:func:`rcc_gym.evaluation.evaluate_policy_with_costs`) take this policy too.
        """
        action, _ = self.policy.predict(observation, deterministic=deterministic)
        return action, None

    def decide(self, obs: Any) -> np.ndarray:
        """One decision (:meth:`predict`'s action); calling the policy holds it ``action_repeat`` periods."""
        return self.predict(obs)[0]

    def __repr__(self) -> str:
        return f"PretrainedPolicy({self.env_id!r}, {self.card.get('algo')!r}, through {self.safety_filter!r})"


def pretrained(env_id: str, root: str | Path | None = None) -> PretrainedPolicy:
    """The trained policy that ships for ``env_id`` (:func:`available`), on the CPU.

    Args:
        env_id: a registered env id, e.g. ``"RCC-7R-Wall-v0"``.
        root: a directory of policies other than the package's (default ``$RCC_GYM_POLICIES``, else the package's).

    Raises:
        InvalidConfigError: none ships for ``env_id`` (one line naming those that do), or its files do not agree.
        MissingExtraError: stable-baselines3 is not installed (the ``train`` extra).
    """
    from rcc_gym.extras import require

    path = policy_path(env_id, root)
    card = read_card(env_id, root)
    require("stable_baselines3", "train", f"rcc_gym.agents.pretrained({env_id!r})")
    expected = card.get("policy_sha256")
    if expected is not None and file_sha256(path) != expected:
        raise InvalidConfigError(f"agent {PRETRAINED}: {path} is not the file its card.json describes (sha256)")
    cls = policy_class(card)
    return PretrainedPolicy(env_id, card, cls.load(str(path), device="cpu"))


def env_id_of(env: Any) -> str:
    """The registered id of ``env`` (``env.spec.id``, else its base env's)."""
    for spec in (getattr(env, "spec", None), getattr(getattr(env, "unwrapped", None), "spec", None)):
        if spec is not None and getattr(spec, "id", None):
            return str(spec.id)
    raise InvalidConfigError(f"agent {PRETRAINED}: the env has no id (env.spec); make it with gym.make(ENV_ID)")


def agent(env: Any, seed: int | None = None) -> PretrainedPolicy:
    """The shipped policy of ``env``'s id as an agent, checked against ``env``'s spaces (``seed`` is unused)."""
    policy = pretrained(env_id_of(env))
    policy.check_env(env)
    return policy


__all__ = [
    "CARD_FILE",
    "POLICIES_ENV",
    "POLICY_FILE",
    "PRETRAINED",
    "PretrainedPolicy",
    "agent",
    "available",
    "card_env_options",
    "policies_dir",
    "policy_path",
    "pretrained",
    "read_card",
    "training_env_options",
]

"""Scripted operators (adversaries, a greedy controller, a teacher) and trained policies, by name.

``"pretrained"`` is the trained policy that ships with the package for the env's id
(:mod:`rcc_gym.agents.shipped`; :func:`pretrained` loads it by env id).

The paper's operator, ``"paper"``, lives with the rest of the paper in
:mod:`rcc_gym.paper.operators`, and RLlib policies in :mod:`rcc_gym.train.rllib_policy`;
they register themselves (:func:`register_operator`, :func:`register_policy_format`), so
that :func:`make_agent` knows them by name too without importing the layers above it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

from rcc_gym.agents import shipped
from rcc_gym.agents.operators import (
    BangBangOperator,
    LimitSeekerOperator,
    ModelAgent,
    Operator,
    PolicyAgent,
    ProportionalOperator,
    RandomOperator,
    RecklessOperator,
    training_env_options,
)
from rcc_gym.agents.shipped import PRETRAINED, PretrainedPolicy, pretrained
from rcc_gym.errors import InvalidConfigError
from rcc_gym.registry import OPERATORS, POLICY_FORMATS


def register_operator(name: str, operator: type[Operator]) -> None:
    """Make ``name`` an agent of :func:`make_agent`: ``operator(env, seed)``.

    :mod:`rcc_gym.paper.operators` registers ``"paper"`` when it is imported, which ``import rcc_gym``
    arranges before the first look-up (:mod:`rcc_gym.registry`): this layer does not import the one above.
    """
    OPERATORS.register(name, operator)


@dataclass(frozen=True)
class PolicyFormat:
    """A kind of trained policy that an agent name may be the path of.

    Args:
        matches: whether a name is a policy of this format (a file, a checkpoint directory).
        agent: ``agent(env, path, seed)``, the policy as an agent (deterministic actions).
        training_env_options: ``training_env_options(path, safety_filter)``, the ``gym.make`` options of the
            training run that an evaluation shares (:func:`rcc_gym.evaluation.with_training_options`).
    """

    matches: Callable[[str], bool]
    agent: Callable[[gym.Env, str, int | None], Any]
    training_env_options: Callable[[str, str], dict[str, Any]]


def register_policy_format(name: str, policy: PolicyFormat) -> None:
    """Make the paths that ``policy.matches`` agents of :func:`make_agent`.

    This package's stable-baselines3 ``.zip`` is ``"sb3"``; :mod:`rcc_gym.train.rllib_policy` registers
    ``"rllib"`` (a checkpoint directory of ``python -m train --backend rllib``) when it is imported.
    """
    POLICY_FORMATS.register(name, policy)


def policy_format(name: str) -> PolicyFormat | None:
    """The format of the trained policy at path ``name``, or ``None`` when it is none (an operator's name, say)."""
    return next((policy for policy in POLICY_FORMATS.values() if policy.matches(name)), None)


def _scripted_operators() -> None:
    from rcc_gym.agents.nearest import NearestConfigurationOperator

    for name, operator in {
        "reckless": RecklessOperator,
        "random": RandomOperator,
        "bangbang": BangBangOperator,
        "limit_seeker": LimitSeekerOperator,
        "proportional": ProportionalOperator,
        "nearest": NearestConfigurationOperator,  # joint-velocity or hybrid actions
    }.items():
        register_operator(name, operator)


# Added as a loader, after those of `import rcc_gym`: the operators of the layers above (the paper's) come first.
OPERATORS.add_loader(_scripted_operators)


def _is_sb3_zip(name: str) -> bool:
    return name.endswith(".zip") and Path(name).is_file()


register_policy_format("sb3", PolicyFormat(_is_sb3_zip, PolicyAgent, training_env_options))


def operators() -> dict[str, type[Operator]]:
    """The scripted operators by name, the paper's among them."""
    return dict(OPERATORS)


def make_agent(name: str, env: gym.Env, seed: int | None = None) -> Operator | PolicyAgent | PretrainedPolicy:
    """An operator by name (:func:`operators`), an SB3 policy from a ``.zip`` path, or an RLlib checkpoint directory.

    ``"pretrained"`` is the policy shipped for ``env``'s id (``env.spec.id``, :func:`pretrained`), checked
    against ``env``'s observation and action shapes.
    """
    known = operators()
    if name in known:
        return known[name](env, seed)
    if name == PRETRAINED:
        return shipped.agent(env, seed)
    if name.endswith(".zip") and not Path(name).is_file():
        raise InvalidConfigError(f"agent: no policy file {name!r}")
    policy = policy_format(name)
    if policy is not None:
        return policy.agent(env, name, seed)
    raise InvalidConfigError(
        f"agent must be one of {sorted(known)}, {PRETRAINED!r}, a path to a .zip or an RLlib checkpoint directory, "
        f"got {name!r}"
    )


__all__ = [
    "BangBangOperator",
    "LimitSeekerOperator",
    "ModelAgent",
    "Operator",
    "PolicyAgent",
    "PolicyFormat",
    "PretrainedPolicy",
    "ProportionalOperator",
    "RandomOperator",
    "RecklessOperator",
    "make_agent",
    "operators",
    "policy_format",
    "pretrained",
    "register_operator",
    "register_policy_format",
    "training_env_options",
]

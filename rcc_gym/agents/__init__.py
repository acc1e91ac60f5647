"""Scripted operators (adversaries, a greedy controller, a teacher) and trained policies, by name.

The paper's operator, ``"paper"``, lives with the rest of the paper in
:mod:`rcc_gym.paper.operators`; :func:`make_agent` knows it by name too.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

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
from rcc_gym.errors import InvalidConfigError


def operators() -> dict[str, type[Operator]]:
    """The scripted operators by name, the paper's among them."""
    from rcc_gym.agents.nearest import NearestConfigurationOperator
    from rcc_gym.paper.operators import PaperOperator  # imported here: rcc_gym.paper builds on this package

    return {
        "paper": PaperOperator,
        "reckless": RecklessOperator,
        "random": RandomOperator,
        "bangbang": BangBangOperator,
        "limit_seeker": LimitSeekerOperator,
        "proportional": ProportionalOperator,
        "nearest": NearestConfigurationOperator,  # joint-velocity or hybrid actions
    }


def make_agent(name: str, env: gym.Env, seed: int | None = None) -> Operator | PolicyAgent:
    """An operator by name (:func:`operators`), an SB3 policy from a ``.zip`` path, or an RLlib checkpoint directory."""
    known = operators()
    if name in known:
        return known[name](env, seed)
    if name.endswith(".zip"):
        if not Path(name).is_file():
            raise InvalidConfigError(f"agent: no policy file {name!r}")
        return PolicyAgent(env, name, seed)
    if Path(name).is_dir():  # an RLlib checkpoint of `python -m train --backend rllib` (needs rcc_gym[ray])
        from rcc_gym.train.rllib_policy import RllibAgent, is_rllib_checkpoint

        if is_rllib_checkpoint(name):
            return RllibAgent(env, name, seed)
    raise InvalidConfigError(
        f"agent must be one of {sorted(known)}, a path to a .zip or an RLlib checkpoint directory, got {name!r}"
    )


__all__ = [
    "BangBangOperator",
    "LimitSeekerOperator",
    "ModelAgent",
    "Operator",
    "PolicyAgent",
    "ProportionalOperator",
    "RandomOperator",
    "RecklessOperator",
    "make_agent",
    "operators",
    "training_env_options",
]

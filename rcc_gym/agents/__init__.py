"""Scripted operators: the paper's trajectories, adversaries, and trained policies."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from rcc_gym.agents.operators import (
    BangBangOperator,
    LimitSeekerOperator,
    Operator,
    PolicyAgent,
    RandomOperator,
    RecklessOperator,
    training_env_options,
)
from rcc_gym.agents.paper import PaperOperator
from rcc_gym.errors import InvalidConfigError

OPERATORS: dict[str, type[Operator]] = {
    "paper": PaperOperator,
    "reckless": RecklessOperator,
    "random": RandomOperator,
    "bangbang": BangBangOperator,
    "limit_seeker": LimitSeekerOperator,
}


def make_agent(name: str, env: gym.Env, seed: int | None = None) -> Operator | PolicyAgent:
    """An operator by name (:data:`OPERATORS`), or a stable-baselines3 policy from a ``.zip`` path."""
    if name in OPERATORS:
        return OPERATORS[name](env, seed)
    if name.endswith(".zip"):
        if not Path(name).is_file():
            raise InvalidConfigError(f"agent: no policy file {name!r}")
        return PolicyAgent(env, name, seed)
    raise InvalidConfigError(f"agent must be one of {sorted(OPERATORS)} or a path to a .zip, got {name!r}")


__all__ = [
    "OPERATORS",
    "BangBangOperator",
    "LimitSeekerOperator",
    "Operator",
    "PaperOperator",
    "PolicyAgent",
    "RandomOperator",
    "RecklessOperator",
    "make_agent",
    "training_env_options",
]

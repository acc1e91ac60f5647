"""Gymnasium environments: reaching with a 3R planar arm and a 7R arm (with or without a wall)."""

from rcc_gym.envs.reach import ACTION_TYPES, COST_KINDS, VIOLATION_TOLERANCE, ArmReachEnv
from rcc_gym.envs.registration import ENV_IDS, FILTER_NAMES, make_env, register_envs

__all__ = [
    "ACTION_TYPES",
    "COST_KINDS",
    "ENV_IDS",
    "FILTER_NAMES",
    "VIOLATION_TOLERANCE",
    "ArmReachEnv",
    "make_env",
    "register_envs",
]

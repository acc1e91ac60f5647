"""rcc_gym: Gymnasium arm-reaching environments with a constraint-compliant safety filter."""

from rcc_gym.errors import (
    InvalidActionError,
    InvalidConfigError,
    InvalidLimitsError,
    InvalidStateError,
    RccGymError,
)

__version__ = "0.1.0"

__all__ = [
    "InvalidActionError",
    "InvalidConfigError",
    "InvalidLimitsError",
    "InvalidStateError",
    "RccGymError",
    "__version__",
]

from rcc_gym.envs.registration import register_envs as _register_envs

_register_envs()

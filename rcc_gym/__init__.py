"""rcc_gym: Gymnasium arm-reaching environments with a constraint-compliant safety filter."""

import os as _os
import sys as _sys

# MuJoCo picks its OpenGL backend at import: on a headless Linux machine, default to EGL
# (offscreen rendering) unless the user chose one. Must run before mujoco is imported.
if _sys.platform.startswith("linux") and "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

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

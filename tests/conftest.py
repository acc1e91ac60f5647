"""Test-session setup that must run before any test module imports MuJoCo."""

import os
import sys

# MuJoCo picks its OpenGL backend when it is first imported, and some test modules import it
# before rcc_gym (which sets the same default): headless Linux renders offscreen through EGL.
if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

"""Setup that must run before any test module imports MuJoCo or declares a property test."""

from __future__ import annotations

import os
import sys

import pytest
from hypothesis import HealthCheck, settings

# MuJoCo picks its OpenGL backend when it is first imported, and some test modules import it
# before rcc_gym (which sets the same default): headless Linux renders offscreen through EGL.
if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

# -- hypothesis profiles ----------------------------------------------------------------------
#
# "ci" (the default): derandomized, so every run draws the same examples (a red CI run is a
# real regression, not a lucky draw, and is reproduced by rerunning it); each property test
# runs the number of examples its own @settings gives, CI_EXAMPLES where it gives none.
# "deep" (HYPOTHESIS_PROFILE=deep, or `make test-deep`): randomized, DEEP_FACTOR times as many
# examples as in "ci" for every property test, to search for new counterexamples. A failure it
# finds is printed with its @reproduce_failure blob; add it as an @example to keep it.
# Loaded here, before any test module is imported, so that every @settings inherits it.

CI_EXAMPLES = 50
DEEP_FACTOR = 20

settings.register_profile(
    "ci",
    derandomize=True,
    max_examples=CI_EXAMPLES,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "deep",
    derandomize=False,
    max_examples=CI_EXAMPLES * DEEP_FACTOR,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
settings.load_profile(PROFILE)


def pytest_report_header(config: pytest.Config) -> str:
    return f"hypothesis profile: {PROFILE} ({settings.default!r})"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under "deep", scale the examples of property tests that set their own ``max_examples``.

    A test's own ``@settings(max_examples=...)`` overrides the profile's; hypothesis keeps those
    settings on the wrapped test (``_hypothesis_internal_use_settings``, stable across 6.x). A
    missing attribute is an error rather than a silently shallow "deep" run.
    """
    if PROFILE != "deep":
        return
    seen: set[int] = set()
    for item in items:
        test = getattr(item, "obj", None)
        if not getattr(test, "is_hypothesis_test", False) or id(test) in seen:
            continue
        seen.add(id(test))
        own = getattr(test, "_hypothesis_internal_use_settings", None)
        if own is None:
            raise pytest.UsageError(f"cannot read the hypothesis settings of {item.nodeid}")
        if own.max_examples != settings.default.max_examples:  # else it has the profile's already
            test._hypothesis_internal_use_settings = settings(
                own, max_examples=own.max_examples * DEEP_FACTOR, derandomize=False
            )

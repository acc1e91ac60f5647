r"""A scripted person: what the tests and the docs' figure do at the controls, headless.

:func:`person` drags the target from the arm's start at a brisk mouse
speed (:data:`DRAG_SPEED`) along the legs of :data:`WAYPOINTS`, resting a
second at each waypoint and pressing Home (reset) between legs — for the
wall env: into the middle of the wall, through it and behind it; then, from
the start again, past the base joint's range behind the arm and out of
reach above it — then presses keys: the arrows and Page Up/Down step the
target about, and Home resets.
"""

from __future__ import annotations

import numpy as np

from rcc_gym.errors import InvalidConfigError
from rcc_gym.teleop.events import Event, MoveTarget, Reset, ToggleFilter, drag, hold

DRAG_SPEED = 0.5
"""Speed [m/s] of the scripted drags."""

REST = 1.0
"""Rest at each waypoint [s]."""

WAYPOINTS: dict[str, list[list[tuple[float, float, float]]]] = {
    # World (x, y, z) [m]. The wall is the plane x = 0.45 m, |y| < 0.3 m, z < 0.8 m.
    "RCC-7R-Wall-v0": [[(0.3, 0.0, 0.45), (0.75, 0.0, 0.45), (0.75, 0.1, 0.2)], [(-0.6, 0.3, 0.4), (0.0, 0.0, 1.6)]],
    "RCC-7R-Reach-v0": [[(0.3, 0.0, 0.45), (0.75, 0.0, 0.45)], [(-0.6, 0.3, 0.4), (0.0, 0.0, 1.6)]],
    # The planar 3R (x, y; z is ignored): behind the base (past joint 1's range), out of reach, along -y.
    "RCC-3R-Reach-v0": [[(-0.6, -0.3, 0.0), (1.2, 0.0, 0.0)], [(0.0, -0.85, 0.0)]],
}
"""Where :func:`person` drags the target, per env id: legs of waypoints, each from the start."""


def person(env_id: str, start: np.ndarray, dt: float, filter_off: bool = False, keys: bool = True) -> list[list[Event]]:
    """The scripted person's events, one list per control period ``dt`` [s], from the target's ``start`` [m] (x, y, z).

    ``filter_off`` switches the filter off in the first period (the same
    person without the filter); ``keys`` adds the key presses after the drags.
    """
    if env_id not in WAYPOINTS:
        raise InvalidConfigError(f"env must be one of {sorted(WAYPOINTS)}, got {env_id!r}")
    rest = max(1, round(REST / dt))
    script: list[list[Event]] = hold(rest, ToggleFilter()) if filter_off else hold(rest)
    home = tuple(float(c) for c in start)
    for leg, waypoints in enumerate(WAYPOINTS[env_id]):
        if leg:
            script += hold(rest, Reset())
        points = [home, *waypoints]
        for a, b in zip(points, points[1:], strict=False):
            script += drag([a, b], DRAG_SPEED, dt)
            script += hold(rest)
    if keys:
        script += hold(rest, Reset())
        presses = [(0.02, 0.0, 0.0)] * 15 + [(0.0, 0.02, 0.0)] * 10 + [(0.0, 0.0, -0.02)] * 10
        for delta in presses:  # one press every 5 periods, as a held key repeats
            script += [[MoveTarget(delta)]] + [[] for _ in range(4)]
        script += hold(rest) + hold(rest, Reset())
    return script

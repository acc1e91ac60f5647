r"""What a person (or a script standing in for one) does at the controls: events, and where they come from.

The teleoperation loop (:class:`~rcc_gym.teleop.loop.TeleopLoop`) reads a
list of events once per control period from an :class:`EventSource`. An
event moves the target (by a step or to a point), puts the arms and the
target back where they started, switches the filter on or off, or ends the
run. Positions are world coordinates [m] (x, y, z); an arm that controls
fewer axes (the planar 3R: x, y) uses its own and ignores the rest.

Sources: :class:`ScriptedSource` replays events tick by tick (the tests and
the figure drive the loop with it, headless); :class:`KeySource` turns key
codes into events (the viewer's keyboard, :mod:`rcc_gym.teleop.viewer`).
"""

from __future__ import annotations

import math
import queue
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rcc_gym.errors import InvalidConfigError


@dataclass(frozen=True)
class MoveTarget:
    """Move the target by ``delta`` [m], world (x, y, z)."""

    delta: tuple[float, float, float]


@dataclass(frozen=True)
class SetTarget:
    """Put the target at ``position`` [m], world (x, y, z) (a mouse drag of the target marker)."""

    position: tuple[float, float, float]


@dataclass(frozen=True)
class Reset:
    """Both arms back at rest at their start configuration, the target at its start (the counts are kept)."""


@dataclass(frozen=True)
class ToggleFilter:
    """Switch the filter off (the arm executes the raw command) or back on."""


@dataclass(frozen=True)
class Quit:
    """End the run."""


Event = MoveTarget | SetTarget | Reset | ToggleFilter | Quit


class EventSource(Protocol):
    """Where the loop's events come from; polled once per control period."""

    def poll(self, target: np.ndarray) -> list[Event]:
        """The events since the last poll. ``target``: where the target is now [m], world (x, y, z), shape (3,)."""
        ...


class ScriptedSource:
    """Events given per tick: tick ``k`` (0-based, the ``k``-th poll) gets ``script[k]``; a :class:`Quit` after the end.

    Args:
        script: one sequence of events per control period.
    """

    def __init__(self, script: Sequence[Sequence[Event]]) -> None:
        self.script = [list(events) for events in script]
        self.tick = 0

    def poll(self, target: np.ndarray) -> list[Event]:
        events = self.script[self.tick] if self.tick < len(self.script) else [Quit()]
        self.tick += 1
        return events

    def __len__(self) -> int:
        return len(self.script)


def drag(waypoints: Iterable[Sequence[float]], speed: float, dt: float) -> list[list[Event]]:
    """A script that drags the target along straight segments through ``waypoints`` [m] at ``speed`` [m/s].

    One :class:`SetTarget` per control period ``dt`` [s], as a mouse drag
    gives; the first waypoint is where the drag starts.
    """
    if not (speed > 0.0 and dt > 0.0):
        raise InvalidConfigError(f"speed [m/s] and dt [s] must be > 0, got {speed!r}, {dt!r}")
    points = [np.asarray(p, dtype=float) for p in waypoints]
    if len(points) < 2 or any(p.shape != (3,) for p in points):
        raise InvalidConfigError("waypoints: two or more (x, y, z) points [m] are needed")
    script: list[list[Event]] = []
    for a, b in zip(points, points[1:], strict=False):
        steps = max(1, math.ceil(float(np.linalg.norm(b - a)) / (speed * dt)))
        for k in range(1, steps + 1):
            p = a + (b - a) * k / steps
            script.append([SetTarget((float(p[0]), float(p[1]), float(p[2])))])
    return script


def hold(ticks: int, *first: Event) -> list[list[Event]]:
    """A script of ``ticks`` control periods with the events ``first`` in the first one and nothing after."""
    return [list(first)] + [[] for _ in range(ticks - 1)]


# GLFW key codes (the viewer passes them to its key callback).
KEY_INSERT, KEY_RIGHT, KEY_LEFT, KEY_DOWN, KEY_UP = 260, 262, 263, 264, 265
KEY_PAGE_UP, KEY_PAGE_DOWN, KEY_HOME, KEY_ESCAPE = 266, 267, 268, 256

KEY_NAMES = {
    KEY_UP: "Up",
    KEY_DOWN: "Down",
    KEY_LEFT: "Left",
    KEY_RIGHT: "Right",
    KEY_PAGE_UP: "Page Up",
    KEY_PAGE_DOWN: "Page Down",
    KEY_HOME: "Home",
    KEY_INSERT: "Insert",
}
"""The keys :class:`KeySource` answers, as the docs and the on-screen help name them."""


class KeySource:
    r"""Key presses as events, the arrows relative to the camera's heading.

    Up / Down move the target away from / toward the viewer along the floor,
    Right / Left to the viewer's right / left, Page Up / Page Down up and
    down, each press by ``step`` [m]; Home is :class:`Reset`, Insert
    :class:`ToggleFilter`. With the camera's azimuth ``a`` (MuJoCo's, [deg]),
    away is ``(cos a, sin a, 0)`` and right ``(sin a, −cos a, 0)``.

    :meth:`press` may be called from another thread (the viewer's); the
    presses queue until the next :meth:`poll`.

    Args:
        step: target displacement per press [m], > 0.
        azimuth: the camera's azimuth [deg] at the time of a press (a
            callable, read at each press).
    """

    def __init__(self, step: float = 0.02, azimuth: Callable[[], float] = lambda: 90.0) -> None:
        if not step > 0.0:
            raise InvalidConfigError(f"step must be > 0 [m], got {step!r}")
        self.step, self.azimuth = float(step), azimuth
        self._queue: queue.SimpleQueue[Event] = queue.SimpleQueue()

    def event(self, key: int) -> Event | None:
        """The event of ``key`` (a GLFW key code), ``None`` for a key it does not answer."""
        if key == KEY_HOME:
            return Reset()
        if key == KEY_INSERT:
            return ToggleFilter()
        a = math.radians(self.azimuth())
        away, right = (math.cos(a), math.sin(a)), (math.sin(a), -math.cos(a))
        planar = {KEY_UP: away, KEY_DOWN: (-away[0], -away[1]), KEY_RIGHT: right, KEY_LEFT: (-right[0], -right[1])}
        s = self.step
        if key in planar:
            dx, dy = planar[key]
            return MoveTarget((s * dx, s * dy, 0.0))
        if key in (KEY_PAGE_UP, KEY_PAGE_DOWN):
            return MoveTarget((0.0, 0.0, s if key == KEY_PAGE_UP else -s))
        return None

    def press(self, key: int) -> None:
        """Queue the event of ``key`` (ignored if it has none)."""
        event = self.event(key)
        if event is not None:
            self._queue.put(event)

    def poll(self, target: np.ndarray) -> list[Event]:
        events = []
        while True:
            try:
                events.append(self._queue.get_nowait())
            except queue.Empty:
                return events

"""A person at the controls: ``rcc-gym teleop``, the loop behind it and the events that drive it.

:class:`TeleopLoop` steps a filtered arm and its raw shadow toward a target
that an :class:`~rcc_gym.teleop.events.EventSource` moves: MuJoCo's viewer
(mouse and keys, :mod:`rcc_gym.teleop.viewer`) for a person, a
:class:`~rcc_gym.teleop.events.ScriptedSource` for the tests and the figure.
"""

from rcc_gym.teleop.events import (
    Event,
    EventSource,
    KeySource,
    MoveTarget,
    Quit,
    Reset,
    ScriptedSource,
    SetTarget,
    ToggleFilter,
)
from rcc_gym.teleop.loop import TELEOP_ENV_IDS, TeleopLoop, TeleopState, realtime_clock

__all__ = [
    "TELEOP_ENV_IDS",
    "Event",
    "EventSource",
    "KeySource",
    "MoveTarget",
    "Quit",
    "Reset",
    "ScriptedSource",
    "SetTarget",
    "TeleopLoop",
    "TeleopState",
    "ToggleFilter",
    "realtime_clock",
]

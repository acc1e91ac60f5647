"""Alias of :mod:`rcc_gym.paper.figures` for ``tests/envs/test_wall.py``, which imports it under this name."""

from rcc_gym.paper.figures import wall_events

__all__ = ["wall_events"]

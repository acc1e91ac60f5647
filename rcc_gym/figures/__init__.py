"""Alias of :mod:`rcc_gym.paper.figures` for ``tests/envs/test_wall.py``, which imports it under this name."""

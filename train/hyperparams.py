"""Alias of :mod:`rcc_gym.train.hyperparams` for ``tests/test_readme.py``, which imports it under this name."""

from rcc_gym.train.hyperparams import load_hyperparams

__all__ = ["load_hyperparams"]

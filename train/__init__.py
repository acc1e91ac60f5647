"""The repository's launcher of :mod:`rcc_gym.train` (not installed): ``python -m train ...`` from the root.

``python -m train --algo ppo --env ID ...`` is ``python -m rcc_gym.train``
and ``python -m train.plot DIR ... --out PNG`` is ``python -m rcc_gym.train.plot``.
"""

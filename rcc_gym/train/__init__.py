"""Stable-baselines3 training on the rcc_gym envs: ``python -m rcc_gym.train --algo ppo --env RCC-3R-Reach-v0 ...``.

Needs the ``train`` extra. From the repository root ``python -m train ...`` is
the same command. Modules: :mod:`rcc_gym.train.cli` (the command),
:mod:`rcc_gym.train.hyperparams` (the YAML file ``hyperparams.yml``, shipped
with the package), :mod:`rcc_gym.train.callbacks` (violation counting,
evaluation), :mod:`rcc_gym.train.curriculum` (the ``hard_starts`` start
curriculum), :mod:`rcc_gym.train.plot` (learning curves), :mod:`rcc_gym.train.export` (a trained
model as a policy that ships with the package, :mod:`rcc_gym.agents.shipped`). Policies are
evaluated by :mod:`rcc_gym.evaluation`. ``--backend rllib`` trains RLlib's PPO
instead (:mod:`rcc_gym.train.rllib`, :mod:`rcc_gym.train.rllib_policy`; the ``ray`` extra).
"""

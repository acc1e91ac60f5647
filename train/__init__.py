"""Stable-baselines3 training on the rcc_gym envs: ``python -m train --algo sac --env RCC-3R-Reach-v0 ...``.

Modules: :mod:`train.cli` (the command), :mod:`train.hyperparams` (the YAML
file), :mod:`train.callbacks` (violation counting, evaluation),
:mod:`train.evaluate` (success and violations of a policy), :mod:`train.plot`
(learning curves).
"""

from train.evaluate import evaluate_policy_with_costs

__all__ = ["evaluate_policy_with_costs"]

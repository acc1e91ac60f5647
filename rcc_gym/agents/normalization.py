"""The observation scaling a policy trained behind SB3's ``VecNormalize`` expects, carried in its ``.zip``.

``python -m train`` with ``normalize`` in the hyperparameters sets
``model.observation_normalizer`` to an :class:`ObservationNormalizer` (and
``model.normalized_observations = True``) that
shares the training ``VecNormalize``'s running statistics; SB3 saves the
attribute with the model, so that the model alone (``PolicyAgent``, the
evaluations) turns a raw observation into what the policy was trained on.
Call :func:`predict` rather than ``model.predict`` on such a model.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rcc_gym.errors import InvalidConfigError


class ObservationNormalizer:
    """``clip((obs - mean)/sqrt(var + epsilon), -clip, clip)``, as ``VecNormalize.normalize_obs``.

    Args:
        rms: running mean and variance with ``mean`` and ``var`` (SB3's ``RunningMeanStd``),
            shared, not copied: the scaling follows the training statistics until saved.
        clip: bound of the scaled observation.
        epsilon: added to the variance.
    """

    def __init__(self, rms: Any, clip: float, epsilon: float) -> None:
        self.rms, self.clip, self.epsilon = rms, float(clip), float(epsilon)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        scaled = (np.asarray(obs, dtype=np.float64) - self.rms.mean) / np.sqrt(self.rms.var + self.epsilon)
        return np.clip(scaled, -self.clip, self.clip).astype(np.float32)


def predict(model: Any, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
    """``model.predict`` on the observation as the model was trained on it (scaled if it carries a normalizer).

    Raises:
        InvalidConfigError: the model was trained on scaled observations (``model.normalized_observations``)
            but its normalizer did not load (SB3 drops an attribute it cannot unpickle, with a warning).
    """
    normalizer = getattr(model, "observation_normalizer", None)
    if normalizer is None and getattr(model, "normalized_observations", False):
        raise InvalidConfigError(
            "the model was trained on scaled observations but its observation_normalizer did not load"
        )
    action, _ = model.predict(obs if normalizer is None else normalizer(obs), deterministic=deterministic)
    return action

r"""A teleoperated run on disk: the driven arm as an episode record, the raw shadow arm beside it.

The ``.npz`` holds the driven arm's per-tick arrays under the names of
:class:`~rcc_gym.evaluation.EpisodeRecord` (so :meth:`EpisodeRecord.load
<rcc_gym.evaluation.EpisodeRecord.load>` and ``rcc-gym plot`` read it as any
episode), the raw shadow arm's under the same names prefixed ``shadow_``,
and the inputs: ``action`` (the operator's end-effector action in [-1, 1],
(T, m)), ``filter_on`` ((T,), whether the filter was on at that tick) and
``target`` (the target of the tick [m], task coordinates, (T, m)).
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np

from rcc_gym.evaluation import EpisodeRecord

SHADOW = "shadow_"
"""Prefix of the raw shadow arm's arrays."""

INPUTS = ("action", "filter_on")
"""The teleoperation inputs saved beside the two records."""


def save_run(path: str | Path, driven: EpisodeRecord, shadow: EpisodeRecord, **inputs: np.ndarray) -> Path:
    """Write the two records and the ``inputs`` (:data:`INPUTS`) to ``path`` (``.npz``)."""
    arrays: dict[str, np.ndarray] = {}
    for prefix, rec in (("", driven), (SHADOW, shadow)):
        for f in fields(rec):
            value = getattr(rec, f.name)
            if value is not None:
                arrays[prefix + f.name] = np.asarray(value)
    arrays.update({k: np.asarray(v) for k, v in inputs.items()})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:  # a file object: np.savez would add ".npz" to a name without it
        np.savez_compressed(fh, **arrays)
    return path


def load_shadow(path: str | Path) -> EpisodeRecord | None:
    """The raw shadow arm's record in a run saved by :func:`save_run`; ``None`` for a plain episode file."""
    with np.load(path) as data:
        if SHADOW + "q" not in data:
            return None
        values = {f.name: data[SHADOW + f.name] for f in fields(EpisodeRecord) if SHADOW + f.name in data}
    values["dt"] = float(values["dt"])
    return EpisodeRecord(**values)

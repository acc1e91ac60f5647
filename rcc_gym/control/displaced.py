r"""Choice of the displaced configuration ``q_b`` in the admissible box (III-C).

The filter works with the velocity ``v_b0 = (q_b - q)/dt`` [rad/s], so that
``q_b = q + v_b0·dt`` lies in ``E_C(k)`` exactly when ``lower <= v_b0 <= upper``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from rcc_gym.control.limits import FloatArray

DisplacedChoice = Literal["centre", "max_deceleration"]


def displaced_velocity(lower: FloatArray, upper: FloatArray, v_dec: FloatArray, choice: DisplacedChoice) -> FloatArray:
    r"""``v_b0`` [rad/s] for the centre (20) or the maximal-deceleration point (21).

    Centre: ``v_b0 = (lower + upper)/2``. Maximal deceleration: ``v_b0 = v_dec``
    (12)-(13), clipped into ``[lower, upper]`` so that rounding (or a box
    tightened by other rows) never puts ``q_b`` outside ``E_C``. Shape (..., n).
    """
    if choice == "centre":
        return 0.5 * (lower + upper)
    return np.minimum(np.maximum(v_dec, lower), upper)

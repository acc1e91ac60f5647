"""The paper's filter as a Gymnasium wrapper."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rcc_gym.control import RccFilter
from rcc_gym.control.limits import FloatArray
from rcc_gym.wrappers.base import CommandFilter


class SafetyFilter(CommandFilter):
    r"""Keep every action constraint-compliant: compatible constraints + displaced configuration.

    Every step, the action (operational or joint-velocity, as the env takes)
    is turned into the joint command of :class:`rcc_gym.control.RccFilter`
    from the env's state ``(q, v(k-1))``, its end-effector Jacobian and, in
    scenes with obstacles, its link/obstacle pairs. The keyword arguments are
    those of :class:`~rcc_gym.control.RccFilter`, with the paper's values as
    defaults (first simulation; the wall env passes the second one's).

    ``info`` gains ``filter_p`` (the scaling factor (26)), ``filter_braking``
    (joints braking by (17)), ``filter_triggered`` (obstacle pairs whose test
    (16) fired), ``filter_fallback`` (the command is the maximal deceleration
    because no scaled command satisfied every row: a state set from outside,
    or an obstacle row violated at ``q_b``) and ``filter_incompatible`` (the
    command still breaks a row: reported, never silent).
    """

    name = "rcc"

    def __init__(
        self,
        env: gym.Env,
        *,
        scheme: str = "displaced",
        displaced: str = "centre",
        law: str = "hierarchy",
        h: float = 10.0,
        damping: float = 1e-3,
        ex_max: float = 1e3,
        variant: str = "U+",
        position_form: str | None = None,
        envelope: float = 0.01,
        stop_test: str = "paper",
    ) -> None:
        options = dict(
            scheme=scheme,
            displaced=displaced,
            law=law,
            h=h,
            damping=damping,
            ex_max=ex_max,
            variant=variant,
            position_form=position_form,
            envelope=envelope,
            stop_test=stop_test,
        )
        super().__init__(env, **options)
        self.filter = RccFilter(self.arm.limits, self.arm.dt, **options)  # type: ignore[arg-type]
        self.fallbacks = 0

    def command(self, action: np.ndarray) -> tuple[FloatArray, dict[str, Any]]:
        arm = self.arm
        kin = arm.kinematics
        obstacles = arm.obstacle_pairs()
        if arm.action_type == "joint_velocity":
            res = self.filter.joint_velocity(arm.q, arm.v, arm.joint_velocity_request(action), obstacles)
        else:
            res = self.filter.operational(
                arm.q, arm.v, kin.ee_jacobian(arm.data), self.desired_target(action), kin.forward, obstacles
            )
        fallback = bool(res.fallback)
        self.fallbacks += fallback
        info = {
            "filter_p": float(res.p),
            "filter_braking": int(np.count_nonzero(res.braking)),
            "filter_triggered": int(np.count_nonzero(res.triggered)),
            "filter_fallback": fallback,
            "filter_incompatible": bool(res.incompatible),
        }
        return res.command, info

"""The paper's filter as a Gymnasium wrapper."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rcc_gym.control.limits import FloatArray
from rcc_gym.wrappers.base import CommandFilter, make_rcc_filter


class SafetyFilter(CommandFilter):
    r"""Keep every action constraint-compliant: compatible constraints + displaced configuration.

    Every step, the action (operational, joint-velocity or hybrid, as the
    env takes) is turned into the joint command of :class:`rcc_gym.control.RccFilter`
    from the env's state ``(q, v(k-1))``, its end-effector Jacobian and, in
    scenes with obstacles, its link/obstacle pairs. The keyword arguments are
    those of :class:`~rcc_gym.control.RccFilter`, with the paper's values as
    defaults (first simulation; the wall env passes the second one's).

    A hybrid action is the operational request ``ẋ + J·v_q`` with ``v_q``
    asked in the task's null space (``null_velocity``): where nothing binds
    (``p = 1``) and every joint has the same room, the command is
    ``v_q + J⁺ẋ``, what the raw arm executes.

    ``info`` gains ``filter_p`` (the scaling factor (26)), ``filter_braking``
    (joints braking by (17)), ``filter_triggered`` (obstacle pairs whose test
    (16) fired), ``filter_fallback`` (the command is the maximal deceleration
    because no scaled command satisfied every row: a state set from outside,
    or an obstacle row violated at ``q_b``) and ``filter_incompatible`` (the
    command still breaks a row: reported, never silent).
    """

    name = "rcc"

    def __init__(self, env: gym.Env, **options: Any) -> None:
        # The options and their defaults are RccFilter's, written once there.
        super().__init__(env, **options)
        self.filter = make_rcc_filter(self.arm, options)
        self.fallbacks = 0

    def command(self, action: np.ndarray) -> tuple[FloatArray, dict[str, Any]]:
        arm = self.arm
        kin = arm.kinematics
        obstacles = arm.obstacle_pairs()
        if arm.action_type == "joint_velocity":
            res = self.filter.joint_velocity(arm.q, arm.v, arm.joint_velocity_request(action), obstacles)
        elif arm.action_type == "hybrid":  # the joint part moves the end effector too, and the null space
            jacobian = kin.ee_jacobian(arm.data)
            xdot, v_q = arm.hybrid_request(action, jacobian)
            target = arm.ee_position + xdot * arm.dt
            res = self.filter.operational(arm.q, arm.v, jacobian, target, kin.forward, obstacles, null_velocity=v_q)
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

r"""The paper's operators: the target trajectories of its two simulations (IV).

Both follow a list of target points, one per iteration (each becomes the
env's target, so reward, ``distance`` and ``is_success`` measure tracking), by asking for the
end-effector velocity that reaches the next point in one period,
``a = (P_k - x)/(dt·ee_speed)`` clipped to [-1, 1] (so a lagging arm is asked
for full speed, as a person pulling a handle would).

* 3R (IV-A): a point moving toward the base about 3 mm per iteration, then a
  new fixed target at 3 s (:func:`rcc_gym.scenarios.paper_3r_targets`). The
  paper's second task on ``q₃`` is a joint-space task the env's action cannot
  express; the core-level run :func:`rcc_gym.scenarios.run_paper_3r` has it.
* 7R with the wall (IV-B): a point that by-passes the wall about 8 mm per
  iteration. The paper does not give its path; ours starts on the arm's right,
  drives the base joint past its limit, runs along the wall's front face and
  then cuts behind it, so the arm must stop on the wall. Not fully feasible,
  on purpose, as in the paper.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from rcc_gym.agents.operators import Operator
from rcc_gym.scenarios import paper_3r_targets

PAPER_7R_START = np.array([-1.2, 0.5, 0.0, 1.0, 0.0, 0.6, 0.0])
"""Start configuration of our IV-B scenario [rad] (the paper does not give one)."""

PAPER_7R_WAYPOINTS = np.array([[-0.25, -0.6, 0.5], [0.46, -0.58, 0.41], [0.7, -0.1, 0.37]])
"""Waypoints [m] after the start: past the base-joint limit, along the wall, behind it."""

PAPER_3R_START = np.array([0.2, 0.7, 0.6])
"""Start configuration of IV-A [rad] (as in :func:`rcc_gym.scenarios.run_paper_3r`)."""


def polyline(points: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` metres along the polyline through ``points`` (shape (k, m))."""
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        count = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        out.extend(a + (b - a) * (i / count) for i in range(1, count + 1))
    return np.array(out)


class PaperOperator(Operator):
    """Follows the target trajectory of the paper's simulation for this arm."""

    name = "paper"

    def __init__(self, env: gym.Env, seed: int | None = None, steps: int = 400) -> None:
        super().__init__(env, seed)
        self.steps = steps
        self.k = 0
        self.targets: np.ndarray | None = None

    @property
    def start(self) -> np.ndarray:
        """The scenario's start configuration, for ``env.reset(options={"q": ...})``."""
        return PAPER_3R_START if self.arm.n == 3 else PAPER_7R_START

    def reset(self) -> None:
        self.k = 0
        x0 = self.arm.kinematics.forward(self.start)
        if self.arm.n == 3:
            self.targets = paper_3r_targets(x0, self.steps, self.arm.dt)
        else:
            path = polyline(np.vstack([x0, PAPER_7R_WAYPOINTS[:, : self.arm.m]]), 0.008)
            hold = np.repeat(path[-1:], max(self.steps - len(path), 0), axis=0)
            self.targets = np.vstack([path, hold])[: self.steps]

    def target(self) -> np.ndarray:
        """The current target point [m]."""
        if self.targets is None:
            self.reset()
        assert self.targets is not None
        return self.targets[min(self.k, len(self.targets) - 1)]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        point = self.target()
        self.k += 1
        self.arm.set_target(point)  # the env's target follows the path: reward and success track it
        request = np.clip((point - self.arm.ee_position) / (self.arm.dt * self.arm.ee_speed), -1.0, 1.0)
        if self.arm.action_type == "hybrid":  # the end effector's path; the joint part is left at 0
            request = np.concatenate([request, np.zeros(self.arm.n)])
        return request.astype(np.float32)

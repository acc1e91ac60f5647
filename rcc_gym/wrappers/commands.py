r"""Action -> joint command for a whole :class:`~rcc_gym.envs.arm_batch.ArmBatch`, one call per step.

Each command maker here is written once and serves both the single env (its
wrapper calls it on a batch of one) and the batched env (on ``N`` rows):

* :class:`RawCommand` — the raw arm's mapping, no constraint;
* :class:`ClipCommand` — the raw command clipped to the velocity limits (7);
* :class:`RccCommand` — the paper's filter (:class:`~rcc_gym.control.RccFilter`)
  on the rows' state ``(q, v(k-1))``, Jacobians and obstacle pairs.

``command(batch, actions)`` takes validated actions (N, a) and returns the
commands (N, n) [rad/s] and the filter's info entries, arrays of shape (N,).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rcc_gym.control import FilterResult, Obstacles, RccFilter
from rcc_gym.control.limits import FloatArray
from rcc_gym.envs.arm_batch import ArmBatch
from rcc_gym.errors import InvalidConfigError

FILTER_INFO_KEYS = ("filter_p", "filter_braking", "filter_triggered", "filter_fallback", "filter_incompatible")
"""The info entries of :class:`RccCommand`, in order."""


class BatchCommand:
    """What every command maker offers: :meth:`command` for N rows, :meth:`command_one` for a batch of one."""

    name = "base"

    def command(self, batch: ArmBatch, actions: FloatArray) -> tuple[FloatArray, dict[str, np.ndarray]]:
        """Joint commands (N, n) [rad/s] for validated actions (N, a), and info entries of shape (N,)."""
        raise NotImplementedError

    def command_one(self, batch: ArmBatch, action: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        """The command (n,) [rad/s] of a batch of one for a validated action (a,), info entries as Python scalars."""
        v, info = self.command(batch, action[None])
        return v[0], {key: value[0].item() for key, value in info.items()}


class RawCommand(BatchCommand):
    """The raw arm: ``v = Jᵀ(JJᵀ + λ²I)⁻¹ẋ`` for operational actions, the scaled action for joint ones."""

    name = "none"

    def command(self, batch: ArmBatch, actions: FloatArray) -> tuple[FloatArray, dict[str, np.ndarray]]:
        """Joint commands (N, n) [rad/s] for validated actions (N, a); no info entries."""
        return batch.raw_command(actions), {}


class ClipCommand(RawCommand):
    """The raw command clipped joint by joint to the velocity limits (7) only."""

    name = "clip"

    def command(self, batch: ArmBatch, actions: FloatArray) -> tuple[FloatArray, dict[str, np.ndarray]]:
        """Joint commands (N, n) [rad/s]: the raw ones clipped to ``[v_min, v_max]``."""
        lim = batch.limits
        return np.clip(batch.raw_command(actions), lim.v_min, lim.v_max), {}


class RccCommand(BatchCommand):
    r"""The paper's filter (Algorithm 2) on every row of a batch.

    Operational actions ask for the task position one period ahead,
    ``X_des = x + ẋ·dt``; joint-velocity actions for ``v_des``; hybrid actions
    for the operational request ``ẋ + J·v_q`` with ``v_q`` in the task's null
    space (``null_velocity``), so that where nothing binds and every joint
    has the same room the command is ``v_q + J⁺ẋ``, what the raw arm executes.

    Args:
        batch: the batch it will filter (its limits and ``dt`` configure the filter).
        options: keyword arguments of :class:`~rcc_gym.control.RccFilter`.
    """

    name = "rcc"

    def __init__(self, batch: ArmBatch, **options: Any) -> None:
        self.filter = make_rcc_filter(batch, options)
        batch.require_pair_geometry()

    def command(self, batch: ArmBatch, actions: FloatArray) -> tuple[FloatArray, dict[str, np.ndarray]]:
        """Joint commands (N, n) [rad/s] for validated actions (N, a), and the entries of :data:`FILTER_INFO_KEYS`."""
        if batch.num_rows == 1:
            v, one = self.command_one(batch, actions[0])
            return v[None], {key: np.array([value]) for key, value in one.items()}
        kin = batch.batch_kinematics
        state = (batch.q, batch.v, batch.ee_jacobian, batch.ee_position, kin.forward)
        res = self._filter(batch, actions, *state, kin.obstacles() if batch.num_pairs else None)
        info = {
            "filter_p": res.p,
            "filter_braking": res.braking.sum(axis=-1),
            "filter_triggered": res.triggered.sum(axis=-1),
            "filter_fallback": res.fallback,
            "filter_incompatible": res.incompatible,
        }
        return res.command, info

    def command_one(self, batch: ArmBatch, action: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        """The command (n,) of a batch of one: the filter's one-state path, without the batch bookkeeping."""
        kin, flt = batch.batch_kinematics, self.filter
        q, v = batch.q[0], batch.v[0]
        obstacles = kin.first_row_obstacles() if batch.num_pairs else None
        if batch.action_type == "joint_velocity":
            res = flt.joint_velocity_command(q, v, batch.joint_velocity_request(action), obstacles)
        else:
            jac, ee = batch.ee_jacobian[0], batch.ee_position[0]
            if batch.action_type == "hybrid":
                xdot, v_q = batch.hybrid_request(action, jac)
                target = ee + xdot * batch.dt
            else:
                v_q, target = None, ee + batch.ee_velocity_request(action) * batch.dt
            res = flt.operational_command(q, v, jac, target, kin.forward_first_row, obstacles, v_q)
        info = {
            "filter_p": res.p,
            "filter_braking": res.braking,
            "filter_triggered": res.triggered,
            "filter_fallback": res.fallback,
            "filter_incompatible": res.incompatible,
        }
        return res.command, info

    def _filter(
        self,
        batch: ArmBatch,
        actions: FloatArray,
        q: FloatArray,
        v: FloatArray,
        jacobian: FloatArray,
        ee: FloatArray,
        forward: Any,
        obstacles: Obstacles | None,
    ) -> FilterResult:
        """The filter on one state or a batch of them (shapes (..., n)), for the batch's action type."""
        flt = self.filter
        if batch.action_type == "joint_velocity":
            return flt.joint_velocity(q, v, batch.joint_velocity_request(actions), obstacles)
        if batch.action_type == "hybrid":
            xdot, v_q = batch.hybrid_request(actions, jacobian)
            return flt.operational(q, v, jacobian, ee + xdot * batch.dt, forward, obstacles, null_velocity=v_q)
        return flt.operational(q, v, jacobian, ee + batch.ee_velocity_request(actions) * batch.dt, forward, obstacles)


def make_command(name: str | None, batch: ArmBatch, options: dict[str, Any] | None = None) -> BatchCommand:
    """The batched command maker named ``name`` (``"none"``/``None``, ``"clip"``, ``"rcc"``, ``"intuitive"``)."""
    options = dict(options or {})
    if name in (None, "none"):
        return RawCommand()
    if name == "clip":
        if options:
            raise InvalidConfigError(f"filter_kwargs: the 'clip' filter takes no options, got {sorted(options)}")
        return ClipCommand()
    if name == "rcc":
        return RccCommand(batch, **options)
    if name == "intuitive":  # the paper's Algorithm 1 strawman
        cmd = RccCommand(batch, **({"scheme": "algorithm1"} | options))
        cmd.name = "intuitive"
        return cmd
    raise InvalidConfigError(f"safety_filter must be one of ('none', 'clip', 'intuitive', 'rcc'), got {name!r}")


def make_rcc_filter(arm: Any, options: dict[str, Any]) -> RccFilter:
    """An :class:`~rcc_gym.control.RccFilter` for ``arm``'s ``limits`` and ``dt`` (an env or a batch).

    An unknown option is an :class:`~rcc_gym.errors.InvalidConfigError` naming it.
    """
    try:
        return RccFilter(arm.limits, arm.dt, **options)
    except TypeError as exc:
        raise InvalidConfigError(f"filter option: {exc}") from exc

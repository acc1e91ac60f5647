r"""PPO-Lagrangian on stable-baselines3: PPO under a constraint on the expected episode cost.

The constrained problem :math:`\max_\pi J_r(\pi)` s.t. :math:`J_c(\pi) \le d` is solved through its
Lagrangian :math:`\min_{\lambda \ge 0} \max_\pi J_r - \lambda (J_c - d)`, as in "Benchmarking Safe
Exploration in Deep Reinforcement Learning" (Ray, Achiam, Amodei 2019) and OmniSafe's ``PPOLag``
("OmniSafe: An Infrastructure for Accelerating Safe Reinforcement Learning Research", Ji et al. 2024):

- **costs**: the cost of a step is each env's ``info["cost"]`` (rcc_gym: the number of limits the
  step broke, :mod:`rcc_gym.envs.reach`, "Cost"; behind ``ActionRepeat`` the count over its control
  periods). SB3 calls ``_update_info_buffer(infos, dones)`` once per vector step of ``collect_rollouts``,
  just before ``rollout_buffer.add``: :class:`PPOLagrangian` reads the costs there into the
  :class:`CostRolloutBuffer` row being filled (plus :math:`\gamma V_c` of the last observation where an
  episode was truncated, as SB3 does for rewards) and sums each env's episode cost.
- **cost critic**: :math:`V_c`, an MLP of the value net's ``net_arch`` in :class:`CostActorCriticPolicy`,
  evaluated on the whole rollout in one batch after it; cost advantages and returns by GAE with the
  reward's ``gamma`` and ``gae_lambda`` (:func:`gae`, "High-Dimensional Continuous Control Using
  Generalized Advantage Estimation", Schulman et al. 2016); trained on the MSE to the cost returns
  (times ``vf_coef``, ``clip_range_vf`` as the value's) for the epochs PPO ran, with the same optimizer.
- **multiplier**: :math:`\lambda \ge 0` [normalized reward advantage per unit of cost advantage], a
  parameter projected onto :math:`\lambda \ge 0` after each step; once per rollout,
  before the policy update, one Adam step (``lagrangian_lr``) of gradient ascent on
  :math:`\lambda (J_c - d)`, i.e. descent on :math:`-\lambda (J_c - d)` (OmniSafe's ``Lagrange``).
  :math:`J_c` [cost per episode] is the mean cost of the episodes that ended in the rollout, or, if
  none did, the mean cost per step times the episode length (the mean of the last episodes, else the
  env spec's ``max_episode_steps``). :math:`d` is ``cost_limit`` [cost per episode].
- **policy**: PPO's clipped surrogate on :math:`(A_r - \lambda A_c) / (1 + \lambda)` (OmniSafe's form;
  "Proximal Policy Optimization Algorithms", Schulman et al. 2017); with ``normalize_advantage``,
  :math:`A_r` is normalized per minibatch (as PPO does) and :math:`A_c` centred (as OmniSafe does) before.

λ and the cost critic live in the policy (``lagrange_multiplier``, ``cost_value_net``), λ's Adam state
in the policy optimizer's last parameter group: a saved model is the two objects SB3 saves for PPO,
so ``PPOLagrangian.load`` restores all of it and ``PPO.load`` (``rcc-gym eval``) loads it to act.
Box observations only (``MlpPolicy``). Logged: ``train/lagrange_multiplier`` (after the update),
``train/episode_cost`` (:math:`J_c`), ``train/episodes_finished``, ``train/cost_value_loss``.
"""

from __future__ import annotations

from functools import partial
from typing import Any, ClassVar, NamedTuple

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.utils import obs_as_tensor
from torch import nn
from torch.nn import functional as F

from rcc_gym.errors import InvalidConfigError

Array = np.ndarray


def gae(
    rewards: Array, values: Array, starts: Array, last_values: Array, dones: Array, gamma: float, gae_lambda: float
) -> tuple[Array, Array]:
    """Advantages and returns (T, N) of GAE(γ, λ), as SB3's ``RolloutBuffer.compute_returns_and_advantage``.

    ``rewards``, ``values`` (T, N): per step (here costs [cost per step] and :math:`V_c`);
    ``starts`` (T, N): 1 where the step's observation began an episode; ``last_values``,
    ``dones`` (N,): the value of the observation after the last step and whether it began a new episode.
    """
    next_values = np.concatenate([values[1:], np.asarray(last_values, np.float32)[None]])
    next_live = 1.0 - np.concatenate([starts[1:], np.asarray(dones, np.float32)[None]])
    deltas = rewards + gamma * next_values * next_live - values
    advantages, last = np.zeros_like(deltas, dtype=np.float32), np.zeros(deltas.shape[1:], np.float32)
    for t in reversed(range(len(deltas))):
        advantages[t] = last = deltas[t] + gamma * gae_lambda * next_live[t] * last
    return advantages, (advantages + values).astype(np.float32)


class CostRolloutBufferSamples(NamedTuple):
    """SB3's ``RolloutBufferSamples`` whose ``advantages`` are the combined ones, and the cost critic's data."""

    observations: th.Tensor
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor  # (A_r - λ A_c) / (1 + λ), after normalization
    returns: th.Tensor
    cost_advantages: th.Tensor  # A_c as computed (not normalized)
    cost_returns: th.Tensor
    old_cost_values: th.Tensor


class CostRolloutBuffer(RolloutBuffer):
    """A ``RolloutBuffer`` with per-step ``costs``, ``cost_values`` and their GAE advantages and returns.

    Its samples combine the advantages with ``penalty`` (λ) and, with ``normalize``, normalize
    :math:`A_r` and :math:`A_c` each per minibatch first (:class:`CostRolloutBufferSamples`).
    """

    COST_ARRAYS = ("costs", "cost_values", "cost_advantages", "cost_returns")
    penalty: float = 0.0
    normalize: bool = False

    def reset(self) -> None:
        super().reset()
        for name in self.COST_ARRAYS:
            setattr(self, name, np.zeros((self.buffer_size, self.n_envs), dtype=np.float32))

    def compute_cost_returns_and_advantage(self, last_cost_values: np.ndarray, dones: np.ndarray) -> None:
        """:func:`gae` of the costs, with the reward's ``gamma`` and ``gae_lambda``."""
        self.cost_advantages, self.cost_returns = gae(
            self.costs, self.cost_values, self.episode_starts, last_cost_values, dones, self.gamma, self.gae_lambda
        )

    def get(self, batch_size: int | None = None) -> Any:
        if not self.generator_ready:  # the base class flattens its own arrays (env-major) on the first call
            for name in self.COST_ARRAYS:
                setattr(self, name, self.swap_and_flatten(getattr(self, name)))
        yield from super().get(batch_size)

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> CostRolloutBufferSamples:  # type: ignore[override]
        base = super()._get_samples(batch_inds, env)
        cost = [self.to_torch(getattr(self, name)[batch_inds].flatten()) for name in self.COST_ARRAYS[1:]]
        reward_adv, cost_adv = base.advantages, cost[1]
        if self.normalize and len(reward_adv) > 1:  # as PPO does (a minibatch of 1 is left alone)
            reward_adv = (reward_adv - reward_adv.mean()) / (reward_adv.std() + 1e-8)
            # Centred only, as OmniSafe's PPOLag: scaled to unit spread, the near-zero cost advantages of a
            # safe policy would be the cost critic's noise magnified.
            cost_adv = cost_adv - cost_adv.mean()
        combined = (reward_adv - self.penalty * cost_adv) / (1.0 + self.penalty)
        return CostRolloutBufferSamples(*base._replace(advantages=combined), cost[1], cost[2], cost[0])


class CostActorCriticPolicy(ActorCriticPolicy):
    """SB3's actor-critic plus ``cost_value_net`` (:math:`V_c`) and the multiplier ``lagrange_multiplier``.

    :math:`V_c` is an MLP of the value net's ``net_arch`` on the value features, initialized as the value
    net. The optimizer holds λ alone in its last parameter group (no loss but λ's own gives it a gradient).
    """

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        arch = self.net_arch.get("vf", []) if isinstance(self.net_arch, dict) else self.net_arch
        self.cost_value_net = nn.Sequential(*create_mlp(self.features_dim, 1, list(arch), self.activation_fn))
        if self.ortho_init:
            self.cost_value_net.apply(partial(self.init_weights, gain=np.sqrt(2)))
            self.init_weights(self.cost_value_net[-1], gain=1.0)
        self.lagrange_multiplier = nn.Parameter(th.zeros(()))
        rest = [p for name, p in self.named_parameters() if name != "lagrange_multiplier"]
        groups = [{"params": rest}, {"params": [self.lagrange_multiplier]}]
        self.optimizer = self.optimizer_class(groups, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    def predict_cost_values(self, obs: th.Tensor) -> th.Tensor:
        """:math:`V_c(s)` [cost] of a batch of observations, shape (batch, 1)."""
        return self.cost_value_net(super(ActorCriticPolicy, self).extract_features(obs, self.vf_features_extractor))


class PPOLagrangian(PPO):
    """PPO-Lagrangian (see the module docstring).

    SB3's PPO arguments, plus these (keyword only):

    Args:
        cost_limit: :math:`d` [cost per episode]; 0: no violation at all.
        lagrangian_lr: Adam's learning rate of λ (OmniSafe's 0.035); 0 keeps λ fixed.
        lagrangian_init: λ before the first update (OmniSafe's 0.001).

    ``lagrange_multiplier``: λ now (a float).
    """

    policy_aliases: ClassVar[dict[str, type[ActorCriticPolicy]]] = {"MlpPolicy": CostActorCriticPolicy}  # type: ignore[assignment]
    rollout_buffer: CostRolloutBuffer
    policy: CostActorCriticPolicy
    _episode_cost: np.ndarray | None = None  # running cost of each env's episode [cost]

    def __init__(
        self,
        policy: str | type[CostActorCriticPolicy],
        env: Any,
        *,
        cost_limit: float = 0.0,
        lagrangian_lr: float = 0.035,
        lagrangian_init: float = 0.001,
        **kwargs: Any,
    ) -> None:
        for name, value in (
            ("cost_limit", cost_limit),
            ("lagrangian_lr", lagrangian_lr),
            ("lagrangian_init", lagrangian_init),
        ):
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (np.isfinite(value) and value >= 0)
            ):
                raise InvalidConfigError(f"{name} must be a finite number >= 0, got {value!r}")
        self.cost_limit, self.lagrangian_lr, self.lagrangian_init = float(cost_limit), lagrangian_lr, lagrangian_init
        self._finished_costs: list[float] = []
        self._rollout_cost = 0.0
        kwargs["rollout_buffer_class"] = kwargs.get("rollout_buffer_class") or CostRolloutBuffer
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.policy, CostActorCriticPolicy) or not isinstance(self.rollout_buffer, CostRolloutBuffer):
            raise TypeError("PPOLagrangian needs a CostActorCriticPolicy (MlpPolicy) and a CostRolloutBuffer")
        with th.no_grad():
            self.policy.lagrange_multiplier.fill_(self.lagrangian_init)  # a loaded model's is restored after this
        self.policy.optimizer.param_groups[-1]["lr"] = self.lagrangian_lr

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)  # PPO's schedule, on every group: λ's keeps its own rate
        self.policy.optimizer.param_groups[-1]["lr"] = self.lagrangian_lr

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_episode_cost", "_finished_costs", "_rollout_cost"]

    @property
    def lagrange_multiplier(self) -> float:
        """λ ≥ 0, now."""
        return float(self.policy.lagrange_multiplier.detach())

    def update_lagrange_multiplier(self, episode_cost: float) -> float:
        """One Adam step of ascent on λ (J_c − cost_limit), ``episode_cost`` J_c [cost per episode]; λ ≥ 0 after."""
        lam, optimizer = self.policy.lagrange_multiplier, self.policy.optimizer
        optimizer.zero_grad(set_to_none=True)  # the networks get no gradient, so the step moves λ alone
        (-lam * (float(episode_cost) - self.cost_limit)).backward()
        optimizer.param_groups[-1]["lr"] = self.lagrangian_lr
        optimizer.step()
        with th.no_grad():
            lam.clamp_(min=0.0)
        optimizer.zero_grad(set_to_none=True)
        return self.lagrange_multiplier

    def rollout_episode_cost(self) -> tuple[float, int]:
        """J_c of the last rollout [cost per episode] and how many episodes ended in it."""
        if self._finished_costs:
            return float(np.mean(self._finished_costs)), len(self._finished_costs)
        lengths = [info["l"] for info in self.ep_info_buffer]  # control periods (Monitor is inside ActionRepeat)
        length = np.mean(lengths) if lengths else getattr(self.env.get_attr("spec")[0], "max_episode_steps", None)
        length = None if length is None else length / int(getattr(self, "action_repeat", 1))  # in decisions
        per_step = self._rollout_cost / (self.n_steps * self.n_envs)
        return float(per_step * (length or self.n_steps)), 0

    def _cost_values(self, obs: np.ndarray) -> np.ndarray:
        with th.no_grad():
            return self.policy.predict_cost_values(obs_as_tensor(obs, self.device)).cpu().numpy().ravel()

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        out = super()._setup_learn(*args, **kwargs)
        if self.num_timesteps == 0 or self._episode_cost is None:  # the envs were reset
            self._episode_cost = np.zeros(self.n_envs)
        return out

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: Array | None = None) -> None:
        super()._update_info_buffer(infos, dones)
        costs = np.array([info["cost"] for info in infos], dtype=np.float32)
        self._rollout_cost += float(costs.sum())
        self._episode_cost += costs
        ended = np.asarray(dones, dtype=bool)
        self._finished_costs += self._episode_cost[ended].tolist()
        self._episode_cost[ended] = 0.0
        cut = [i for i in np.flatnonzero(ended) if infos[i].get("TimeLimit.truncated", False)]
        if cut:  # a truncated episode goes on: bootstrap with V_c of its last observation, as SB3 the reward
            costs[cut] += self.gamma * self._cost_values(np.stack([infos[i]["terminal_observation"] for i in cut]))
        self.rollout_buffer.costs[self.rollout_buffer.pos] = costs

    def collect_rollouts(self, env: Any, callback: Any, rollout_buffer: Any, n_rollout_steps: int) -> bool:
        self._finished_costs, self._rollout_cost = [], 0.0
        if not super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps):
            return False
        obs = rollout_buffer.observations  # (n_steps, n_envs, *obs_shape): V_c in one batch
        rollout_buffer.cost_values = self._cost_values(obs.reshape(-1, *obs.shape[2:])).reshape(obs.shape[:2])
        rollout_buffer.compute_cost_returns_and_advantage(self._cost_values(self._last_obs), self._last_episode_starts)
        return True

    def train(self) -> None:
        episode_cost, finished = self.rollout_episode_cost()
        lam = self.update_lagrange_multiplier(episode_cost)
        self.rollout_buffer.penalty, self.rollout_buffer.normalize = lam, self.normalize_advantage
        normalize, updates = self.normalize_advantage, self._n_updates
        self.normalize_advantage = False  # the buffer normalizes A_r and A_c, each, then combines them
        try:
            super().train()
        finally:
            self.normalize_advantage = normalize
        losses = self._train_cost_critic(self._n_updates - updates)
        self.logger.record("train/lagrange_multiplier", lam)
        self.logger.record("train/episode_cost", episode_cost)
        self.logger.record("train/episodes_finished", finished)
        self.logger.record("train/cost_value_loss", float(np.mean(losses)) if losses else float("nan"))

    def _train_cost_critic(self, epochs: int) -> list[float]:
        """``epochs`` passes of minibatches of MSE(V_c, cost returns), as PPO's value loss; the losses."""
        clip = None if self.clip_range_vf is None else self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]
        optimizer, losses = self.policy.optimizer, []
        for _ in range(epochs):
            for data in self.rollout_buffer.get(self.batch_size):
                values = self.policy.predict_cost_values(data.observations).flatten()
                if clip is not None:
                    values = data.old_cost_values + th.clamp(values - data.old_cost_values, -clip, clip)
                loss = F.mse_loss(data.cost_returns, values)
                optimizer.zero_grad(set_to_none=True)  # only V_c (and a shared extractor) get a gradient
                (self.vf_coef * loss).backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                optimizer.step()
                losses.append(loss.item())
        return losses

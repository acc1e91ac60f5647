r"""A teacher's episodes in an off-policy learner's replay buffer (``--algo her``'s ``replay_demonstrations`` key).

Before SAC (or TQC) takes its first step, the nearest-configuration teacher
(:class:`~rcc_gym.agents.nearest.NearestConfigurationOperator`: straight in
joint space to a nearest configuration that reaches the target, round the
wall through a via configuration) runs ``episodes`` episodes through the
training env itself — the same filter, decision rate and sparse reward — and
every decision goes into the replay buffer as if the learner had made it
(:func:`fill_replay_buffer`). With HER's relabelling each of those decisions
is replayed with goals the teacher reached later, so from the first update
the critic sees joint paths that reach, including those that avoid the
posture traps where end-effector greed stops. Optionally ``gradient_steps``
updates of the learner on that buffer alone follow, before any decision of
its own (:func:`pretrain`), and with ``bc_weight > 0`` SAC's actor is also
pulled toward the teacher's actions wherever its critic rates them above the
actor's own (:class:`SACWithDemonstrations`: the behaviour-cloning loss with
the "Q filter" of Nair et al., "Overcoming Exploration in Reinforcement
Learning with Demonstrations", 2018).

The teacher's decisions are env decisions: the run's metrics count them
(``demonstrations.decisions``) apart from the learner's ``timesteps``.
Demonstration seeds start at :data:`~rcc_gym.train.demonstrations.DEMONSTRATION_SEED_OFFSET`
past the run's seed, apart from the training and evaluation episodes.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC

from rcc_gym.agents.nearest import TEACHER_GAIN, NearestConfigurationOperator, NearestSolver
from rcc_gym.errors import InvalidConfigError
from rcc_gym.train.demonstrations import option_mapping

DEFAULTS: dict[str, Any] = {
    "episodes": 200,
    "gain": TEACHER_GAIN,
    "starts": 4,
    "gradient_steps": 0,
    "bc_weight": 0.0,
    "bc_batch_size": 256,
    "q_filter": True,
}
"""The key's entries and their defaults: teacher episodes (rounded up to whole rounds of the
``n_envs`` envs, :func:`fill_replay_buffer`), the teacher's joint gain [1/s], the solver's random starts, the learner's
updates on the demonstrations alone before it acts, and the weight and minibatch of the actor's
cloning loss (SAC only; 0: none) and whether the Q filter gates it."""


TEACHER_ACTIONS = ("joint_velocity", "hybrid")
"""The action types the teacher acts in (:class:`~rcc_gym.agents.nearest.NearestConfigurationOperator`)."""


@dataclass(frozen=True)
class TeacherDecisions:
    """The teacher's decisions as the learner would have seen and made them.

    Attributes:
        observations: the observation of each decision, (D, ...) per key of a ``Dict`` space (else one array).
        actions: (D, a) float32, the teacher's actions in [-1, 1].
        record: ``episodes``, ``decisions``, ``success_rate``, ``violating_control_steps`` (the filter's
            guarantee: 0) and ``wall_clock_s``, for the metrics.
    """

    observations: dict[str, np.ndarray] | np.ndarray
    actions: np.ndarray
    record: dict[str, Any]


def parse_replay_demonstrations(value: Any) -> dict[str, Any] | None:
    """The ``replay_demonstrations`` key of a block, with :data:`DEFAULTS` filled in; ``None`` when absent or false."""
    out = option_mapping("replay_demonstrations", value, DEFAULTS)
    if out is None:
        return None
    for key, low in (("episodes", 1), ("starts", 0), ("gradient_steps", 0), ("bc_batch_size", 1)):
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise InvalidConfigError(f"replay_demonstrations.{key} must be an integer >= {low}, got {v!r}")
    gain = out["gain"]
    if isinstance(gain, bool) or not isinstance(gain, int | float) or not gain > 0.0:
        raise InvalidConfigError(f"replay_demonstrations.gain must be a number > 0 [1/s], got {gain!r}")
    if not isinstance(out["q_filter"], bool):
        raise InvalidConfigError(f"replay_demonstrations.q_filter must be true or false, got {out['q_filter']!r}")
    weight = out["bc_weight"]
    if isinstance(weight, bool) or not isinstance(weight, int | float) or not weight >= 0.0:
        raise InvalidConfigError(f"replay_demonstrations.bc_weight must be a number >= 0, got {weight!r}")
    return out


def fill_replay_buffer(
    replay_buffer: Any,
    venv: Any,
    episodes: int,
    seed: int,
    gain: float = DEFAULTS["gain"],
    starts: int = DEFAULTS["starts"],
) -> TeacherDecisions:
    """Run the teacher in ``venv`` and add each decision to ``replay_buffer``; the decisions, and what it did.

    Args:
        replay_buffer: an SB3 replay buffer for ``venv``'s spaces and number of envs (``HerReplayBuffer``
            included: whole episodes, so its relabelling sees each one end).
        venv: an SB3 ``VecEnv`` of single rcc_gym envs with :data:`TEACHER_ACTIONS` (the training env's
            construction; its own instance, so the training episodes' seeds are untouched).
        episodes: teacher episodes: every env runs ``ceil(episodes / num_envs)`` or more (episodes that
            end together: exactly that many); an env's episode still open when the last env finishes
            is stored and ended there (``HerReplayBuffer.truncate_last_trajectory``).
        seed: ``venv`` is seeded with it (env ``i``: ``seed + i``), the teachers' solvers with ``seed + i``.
        gain, starts: the teacher's joint gain [1/s] and its solver's random starts.

    Returns:
        The decisions (:class:`TeacherDecisions`); its ``record``'s ``decisions`` counts those of all envs.
    """
    if venv.num_envs != replay_buffer.n_envs:
        raise InvalidConfigError(f"venv has {venv.num_envs} envs, the replay buffer {replay_buffer.n_envs}")
    envs = getattr(venv, "envs", None)
    if envs is None:
        raise InvalidConfigError("the teacher reads each env's state: venv must hold its envs (SB3's DummyVecEnv)")
    t0 = time.perf_counter()
    teachers = []
    for i, env in enumerate(envs):
        arm = env.unwrapped
        if arm.action_type not in TEACHER_ACTIONS:
            raise InvalidConfigError(
                f"replay_demonstrations need an action_type of {TEACHER_ACTIONS}, got {arm.action_type!r}"
            )
        solver = NearestSolver(arm.kinematics, arm.limits, starts=starts)
        teachers.append(NearestConfigurationOperator(env, seed=seed + i, gain=gain, solver=solver))
    venv.seed(seed)
    obs = venv.reset()
    for teacher in teachers:
        teacher.reset()
    rounds = -(-episodes // venv.num_envs)
    finished = np.zeros(venv.num_envs, dtype=int)
    open_steps = np.zeros(venv.num_envs, dtype=int)  # decisions of each env's current episode
    successes: list[bool] = []
    seen: list[Any] = []
    taken: list[np.ndarray] = []
    violating = 0
    while np.any(finished < rounds):
        actions = np.stack([teacher(None) for teacher in teachers])
        new_obs, rewards, dones, infos = venv.step(actions)
        next_obs = (
            {key: value.copy() for key, value in new_obs.items()} if isinstance(new_obs, dict) else new_obs.copy()
        )
        for i in np.flatnonzero(dones):  # the episode's last observation, not the next one's first
            last = infos[i]["terminal_observation"]
            if isinstance(next_obs, dict):
                for key in next_obs:
                    next_obs[key][i] = last[key]
            else:
                next_obs[i] = last
            successes.append(bool(infos[i]["is_success"]))
            finished[i] += 1
            teachers[i].reset()
        replay_buffer.add(obs, next_obs, actions, rewards, dones, infos)
        seen.append(obs)
        taken.append(actions.astype(np.float32))
        violating += sum(int(info.get("violating_control_steps", info.get("cost", 0.0) > 0.0)) for info in infos)
        open_steps = np.where(dones, 0, open_steps + 1)
        obs = new_obs
    if np.any(open_steps > 0) and hasattr(replay_buffer, "truncate_last_trajectory"):
        with warnings.catch_warnings():  # SB3 warns that it truncates: meant here
            warnings.simplefilter("ignore", UserWarning)
            replay_buffer.truncate_last_trajectory()  # HER: an open episode ends here, apart from the learner's
    decisions = len(taken) * venv.num_envs
    if replay_buffer.full:
        raise InvalidConfigError(
            f"buffer_size: the teacher's {decisions} decisions fill the replay buffer "
            f"({replay_buffer.buffer_size} per env); give a larger buffer_size or fewer episodes"
        )
    if isinstance(obs, dict):
        observations: dict[str, np.ndarray] | np.ndarray = {k: np.concatenate([o[k] for o in seen]) for k in obs}
    else:
        observations = np.concatenate(seen)
    record = {
        "episodes": len(successes),
        "decisions": decisions,
        "success_rate": float(np.mean(successes)),
        "violating_control_steps": violating,
        "wall_clock_s": round(time.perf_counter() - t0, 2),
    }
    return TeacherDecisions(observations, np.concatenate(taken), record)


def pretrain(model: Any, gradient_steps: int) -> float:
    """``gradient_steps`` updates of an SB3 off-policy ``model`` on its replay buffer as it stands; wall clock [s].

    The model's logger must be set (:meth:`set_logger`); its learning-rate
    schedule is read at the start of training (progress 1).
    """
    t0 = time.perf_counter()
    if gradient_steps > 0:
        model.train(gradient_steps=gradient_steps, batch_size=model.batch_size)
    return time.perf_counter() - t0


def q_filtered_cloning_loss(
    critic: Any, obs: Any, own: torch.Tensor, teacher: torch.Tensor, q_filter: bool = True
) -> tuple[torch.Tensor, float]:
    r"""``mean(𝟙[Q(s, a_T) > Q(s, π(s))] · ‖π(s) − a_T‖²)`` over a minibatch, and the fraction the filter kept.

    ``critic(obs, actions)`` returns a tuple of (B, 1) value tensors (SB3's
    ``ContinuousCritic``); ``Q`` is their minimum. ``own`` (B, a) carries
    the actor's gradient; the filter itself does not. Without the filter
    (``q_filter=False``) every sample counts: plain behaviour cloning.
    """
    if not q_filter:
        return torch.mean(torch.sum((own - teacher) ** 2, dim=1)), 1.0
    with torch.no_grad():
        q_teacher = torch.min(torch.cat(critic(obs, teacher), dim=1), dim=1).values
        q_own = torch.min(torch.cat(critic(obs, own), dim=1), dim=1).values
        better = (q_teacher > q_own).float()
    return torch.mean(better * torch.sum((own - teacher) ** 2, dim=1)), float(better.mean())


class SACWithDemonstrations(SAC):
    r"""SAC whose actor also imitates the teacher where its critic prefers the teacher's action.

    Each of SAC's actor updates is taken on SAC's actor loss plus
    ``bc_weight · mean over a minibatch of 𝟙[Q(s, a_T) > Q(s, π(s))] · ‖π(s) − a_T‖²``
    (``π(s)`` the actor's deterministic action, ``a_T`` the teacher's, ``Q``
    the smaller of the two critics, the minibatch of ``bc_batch_size`` of
    the teacher's decisions drawn afresh each update): Nair et al.'s (2018)
    sum of the two losses, with their "Q filter", which stops the imitation
    where the learner has found better. The critics' updates are SAC's. The
    teacher's decisions are set with :meth:`set_demonstrations` (not saved
    with the model); without them this is SAC.

    Args:
        bc_weight: the cloning loss's weight, >= 0, against SAC's actor loss (in units of the critic's
            values: with the sparse reward and γ = 0.95, between −20 and 0).
        bc_batch_size: the cloning minibatch.
        q_filter: gate the loss by the critic (else every sample is cloned).
        *args, **kwargs: SAC's.
    """

    def __init__(
        self, *args: Any, bc_weight: float = 1.0, bc_batch_size: int = 256, q_filter: bool = True, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        self.bc_weight, self.bc_batch_size, self.q_filter = float(bc_weight), int(bc_batch_size), bool(q_filter)
        self.demonstrations: TeacherDecisions | None = None
        self._bc_rng = np.random.default_rng(self.seed)
        self._bc_log: list[tuple[float, float]] = []

    def _setup_model(self) -> None:
        super()._setup_model()
        # SB3's SAC backpropagates its actor loss, then steps the actor's optimizer: that step first adds
        # the cloning loss's gradient to the same .grad, so it is one step on the sum of the two losses.
        optimizer = self.actor.optimizer
        sac_step = optimizer.step

        def step(closure: Any = None) -> Any:
            self._add_cloning_gradient()
            return sac_step(closure)

        optimizer.step = step

    def set_demonstrations(self, demonstrations: TeacherDecisions) -> None:
        """The teacher's decisions that the cloning loss draws its minibatches from."""
        self.demonstrations = demonstrations

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "demonstrations", "_bc_rng", "_bc_log"]

    def _add_cloning_gradient(self) -> None:
        """Backpropagate ``bc_weight`` · the Q-filtered cloning loss of one minibatch into the actor's ``.grad``."""
        demos = self.demonstrations
        if demos is None or self.bc_weight == 0.0:
            return
        size = demos.actions.shape[0]
        idx = self._bc_rng.integers(0, size, min(self.bc_batch_size, size))
        obs = self._demo_tensors(demos.observations, idx)
        teacher = torch.as_tensor(demos.actions[idx], device=self.device)
        own = self.actor(obs, deterministic=True)
        imitation, kept = q_filtered_cloning_loss(self.critic, obs, own, teacher, self.q_filter)
        (self.bc_weight * imitation).backward()
        self._bc_log.append((float(imitation.item()), kept))

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self._bc_log = []
        super().train(gradient_steps, batch_size)
        if self._bc_log:
            losses, kept = np.mean(self._bc_log, axis=0)
            # means over this call's updates (unweighted loss); a log line shows the last call's, as SAC's own
            self.logger.record("train/bc_loss", float(losses))
            self.logger.record("train/bc_q_filter_kept", float(kept))

    def _demo_tensors(self, observations: dict[str, np.ndarray] | np.ndarray, idx: np.ndarray) -> Any:
        if isinstance(observations, dict):
            return {k: torch.as_tensor(v[idx], device=self.device) for k, v in observations.items()}
        return torch.as_tensor(observations[idx], device=self.device)

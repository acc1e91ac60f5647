r"""Demonstrations of a teacher through the training filter, and behaviour cloning of them into a PPO policy.

The teacher is :class:`~rcc_gym.agents.nearest.NearestConfigurationOperator`'s
law: joint-velocity actions straight at the nearest configuration whose end
effector is the target (:class:`~rcc_gym.agents.nearest.NearestSolver`,
solved once per episode at reset, with a via configuration where the
straight path would meet an obstacle: :meth:`~rcc_gym.agents.nearest.NearestSolver.path`).
Along its own path that action is a function of the observation (``q`` and
``x*``), so a policy can copy it (a detour's corner aside).

:func:`collect` runs the teacher in the batched env (the training env's id
and options, so the same filter and reward) on fresh episodes, seeded from
:data:`DEMONSTRATION_SEED_OFFSET` apart from the evaluation seeds, and keeps
every step's observation, the teacher's action and the discounted return
from that step (the episode's last reward held for ever after the
truncation, as the teacher sits at the target: the value PPO's bootstrap
aims at). :func:`clone` fits the policy's mean action to the teacher's
(mean squared error) and its value to those returns, and sets the
exploration's ``log_std``: PPO then starts from the teacher's behaviour
(:func:`rcc_gym.train.cli.train` with a ``demonstrations`` key).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from rcc_gym.agents.nearest import TEACHER_GAIN, NearestSolver, heading, straight_action
from rcc_gym.errors import InvalidConfigError
from rcc_gym.evaluation import batched_episodes

DEMONSTRATION_SEED_OFFSET = 3_000_000
"""Seeds of the demonstration episodes start at ``seed + DEMONSTRATION_SEED_OFFSET`` (evaluations: 1 000 000)."""

TEACHERS = ("nearest",)
"""Teachers of the ``demonstrations`` key."""

DEFAULTS: dict[str, Any] = {
    "teacher": "nearest",
    "episodes": 1024,
    "gain": TEACHER_GAIN,
    "starts": 4,
    "epochs": 30,
    "batch_size": 1024,
    "learning_rate": 1e-3,
    "log_std": -2.0,
    "dagger_rounds": 0,
    "dagger_episodes": 256,
    "dagger_every": 10,
    "dagger_epochs": 5,
}
"""The ``demonstrations`` key's entries and their defaults: episodes, the teacher's joint gain [1/s],
the solver's random starts, the cloning's epochs, minibatch, Adam step and final ``log_std``; then
``dagger_rounds`` rounds of DAgger, each running the student on ``dagger_episodes`` episodes,
labelling one step in ``dagger_every`` (:func:`collect` with a ``student``) and cloning the
union again for ``dagger_epochs`` epochs."""


@dataclass(frozen=True)
class Demonstrations:
    """Steps of the teacher's episodes.

    Attributes:
        observations: (S, obs_dim) float32, what the policy saw.
        actions: (S, a) float32, the teacher's actions in [-1, 1].
        returns: (S,) float32, the discounted return from each step.
        successes: (E,) bool, whether each episode ended within the success radius.
        solved: (E,) bool, whether the solver found a nearest configuration (else the drawn one was used).
        violating_steps: control steps of the collection that broke some limit (the filter's guarantee: 0).
        wall_clock_s: time [s] the collection took.
    """

    observations: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    successes: np.ndarray
    solved: np.ndarray
    violating_steps: int
    wall_clock_s: float

    def __add__(self, other: Demonstrations) -> Demonstrations:
        """Both sets of steps and episodes in one (DAgger's aggregation)."""
        return Demonstrations(
            np.concatenate([self.observations, other.observations]),
            np.concatenate([self.actions, other.actions]),
            np.concatenate([self.returns, other.returns]),
            np.concatenate([self.successes, other.successes]),
            np.concatenate([self.solved, other.solved]),
            self.violating_steps + other.violating_steps,
            self.wall_clock_s + other.wall_clock_s,
        )


def option_mapping(key: str, value: Any, defaults: dict[str, Any]) -> dict[str, Any] | None:
    """A block's ``key``, a mapping of options or true: the mapping over ``defaults``; ``None`` if absent or false.

    Raises:
        InvalidConfigError: neither a mapping nor a bool, or an entry ``defaults`` does not have.
    """
    if value is None or value is False:
        return None
    if value is True:
        value = {}
    if not isinstance(value, dict):
        raise InvalidConfigError(f"{key} must be a mapping of {sorted(defaults)} or true, got {value!r}")
    unknown = sorted(set(value) - set(defaults))
    if unknown:
        raise InvalidConfigError(f"{key}: unknown entries {unknown}; allowed: {sorted(defaults)}")
    return defaults | value


def parse_demonstrations(value: Any) -> dict[str, Any] | None:
    """The ``demonstrations`` key of a block, with :data:`DEFAULTS` filled in; ``None`` when absent or false."""
    out = option_mapping("demonstrations", value, DEFAULTS)
    if out is None:
        return None
    if out["teacher"] not in TEACHERS:
        raise InvalidConfigError(f"demonstrations.teacher must be one of {TEACHERS}, got {out['teacher']!r}")
    for key in ("episodes", "epochs", "batch_size", "dagger_episodes", "dagger_every", "dagger_epochs"):
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise InvalidConfigError(f"demonstrations.{key} must be an integer >= 1, got {v!r}")
    for key in ("starts", "dagger_rounds"):
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise InvalidConfigError(f"demonstrations.{key} must be an integer >= 0, got {v!r}")
    for key in ("gain", "learning_rate"):
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0.0:
            raise InvalidConfigError(f"demonstrations.{key} must be a number > 0, got {v!r}")
    if isinstance(out["log_std"], bool) or not isinstance(out["log_std"], int | float):
        raise InvalidConfigError(f"demonstrations.log_std must be a number, got {out['log_std']!r}")
    return out


def collect(
    env_id: str,
    episodes: int,
    seed: int,
    gain: float = DEFAULTS["gain"],
    starts: int = DEFAULTS["starts"],
    gamma: float = 0.99,
    num_envs: int = 64,
    student: Any = None,
    every: int = 10,
    **env_kwargs: Any,
) -> Demonstrations:
    """Run the nearest-configuration teacher on ``episodes`` episodes seeded ``seed + i`` (module docstring).

    ``env_kwargs`` are the training env's (``safety_filter``, ``filter_kwargs``,
    ``success_bonus``...); the action type must be ``"joint_velocity"``.

    With a ``student`` (an SB3 model), the student acts (deterministically)
    and one step in ``every`` is labelled with the teacher's action from
    the state the student reached: the nearest configuration solved again
    from there, seeded with the current configuration and the one solved
    at reset (DAgger: the states the student visits, the teacher's labels;
    straight-line labels, without the detours of :meth:`NearestSolver.path`).
    The returns are then the student's.
    """
    if env_kwargs.get("action_type") != "joint_velocity":
        raise InvalidConfigError(
            "the nearest-configuration teacher needs action_type='joint_velocity', "
            f"got {env_kwargs.get('action_type')!r}"
        )
    if not 0.0 <= gamma <= 1.0:
        raise InvalidConfigError(f"gamma must be in [0, 1], got {gamma!r}")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise InvalidConfigError(f"every must be an integer >= 1, got {every!r}")
    if student is not None:
        from rcc_gym.agents.normalization import predict
    t0 = time.perf_counter()
    obs_rows, act_rows, ret_rows, successes, solved, violating = [], [], [], [], [], 0
    rng = np.random.default_rng(seed)
    for venv, obs in batched_episodes(env_id, episodes, seed, num_envs, env_kwargs):
        arm = venv.unwrapped
        solver = NearestSolver(arm.batch.kinematics, arm.limits, starts=starts)
        q0, targets, drawn = arm.q, arm.target, arm.target_configuration
        goals, via = np.empty_like(q0), np.full_like(q0, np.nan)
        for i in range(venv.num_envs):
            path = solver.path(q0[i], targets[i], drawn[i], rng)
            solved.append(path is not None)
            goals[i] = drawn[i] if path is None else path[-1]
            if path is not None and len(path) == 2:
                via[i] = path[0]
        steps = arm.max_episode_steps
        o = np.empty((steps, *obs.shape), np.float32)
        a = np.empty((steps, venv.num_envs, arm.n), np.float32)
        r = np.empty((steps, venv.num_envs))
        local = NearestSolver(arm.batch.kinematics, arm.limits, starts=0)
        for k in range(steps):
            o[k] = obs
            if student is None:
                q = arm.q
                a[k] = straight_action(q, heading(q, via, goals), arm.limits, gain)
                obs, r[k], _, _, info = venv.step(a[k])
            else:
                if k % every == 0:
                    q = arm.q
                    for i in range(venv.num_envs):
                        near = local.solve(q[i], targets[i], goals[i], rng)
                        a[k, i] = straight_action(q[i], goals[i] if near is None else near, arm.limits, gain)
                obs, r[k], _, _, info = venv.step(predict(student, obs))
            violating += int(np.count_nonzero(info["cost"] > 0.0))
        g = r[-1] / (1.0 - gamma) if gamma < 1.0 else r[-1] * 0.0
        ret = np.empty_like(r)
        for k in range(steps - 1, -1, -1):
            g = r[k] + gamma * g
            ret[k] = g
        keep = slice(None) if student is None else slice(None, None, every)
        obs_rows.append(o[keep].reshape(-1, obs.shape[-1]))
        act_rows.append(a[keep].reshape(-1, arm.n))
        ret_rows.append(ret[keep].reshape(-1))
        successes += info["is_success"].tolist()
    return Demonstrations(
        np.concatenate(obs_rows),
        np.concatenate(act_rows),
        np.concatenate(ret_rows).astype(np.float32),
        np.array(successes, dtype=bool),
        np.array(solved, dtype=bool),
        violating,
        time.perf_counter() - t0,
    )


def clone(
    policy: Any,
    demos: Demonstrations,
    epochs: int = DEFAULTS["epochs"],
    batch_size: int = DEFAULTS["batch_size"],
    learning_rate: float = DEFAULTS["learning_rate"],
    log_std: float = DEFAULTS["log_std"],
    seed: int = 0,
) -> dict[str, float]:
    """Fit an SB3 ``ActorCriticPolicy`` to ``demos``: its mean action to the teacher's, its value to the returns.

    Adam on the sum of the two mean squared errors, minibatches of
    ``batch_size`` for ``epochs`` passes; then ``policy.log_std`` is set to
    ``log_std`` (a Gaussian policy with a small spread, so that PPO's first
    rollouts are the teacher's behaviour). Returns the last epoch's losses
    (``action_mse``, ``value_mse``) and the wall clock [s].
    """
    import torch

    t0 = time.perf_counter()
    device = policy.device
    obs = torch.as_tensor(demos.observations, device=device)
    act = torch.as_tensor(demos.actions, device=device)
    ret = torch.as_tensor(demos.returns, device=device)
    params = [p for name, p in policy.named_parameters() if name != "log_std"]
    optimizer = torch.optim.Adam(params, lr=learning_rate)
    gen = torch.Generator().manual_seed(seed)
    size = obs.shape[0]
    policy.set_training_mode(True)
    act_loss = val_loss = float("nan")
    for _ in range(epochs):
        order = torch.randperm(size, generator=gen)
        sums, count = np.zeros(2), 0
        for begin in range(0, size, batch_size):
            idx = order[begin : begin + batch_size]
            features = policy.extract_features(obs[idx])
            if policy.share_features_extractor:
                latent_pi, latent_vf = policy.mlp_extractor(features)
            else:
                pi_f, vf_f = features
                latent_pi, latent_vf = (
                    policy.mlp_extractor.forward_actor(pi_f),
                    policy.mlp_extractor.forward_critic(vf_f),
                )
            mean = policy.action_net(latent_pi)
            value = policy.value_net(latent_vf).squeeze(-1)
            la = torch.mean((mean - act[idx]) ** 2)
            lv = torch.mean((value - ret[idx]) ** 2)
            optimizer.zero_grad()
            (la + lv).backward()
            optimizer.step()
            sums += (la.item() * len(idx), lv.item() * len(idx))
            count += len(idx)
        act_loss, val_loss = sums / count
    with torch.no_grad():
        policy.log_std.fill_(log_std)
    policy.set_training_mode(False)
    return {"action_mse": float(act_loss), "value_mse": float(val_loss), "wall_clock_s": time.perf_counter() - t0}

r"""``python -m train --algo ppo --backend rllib``: RLlib PPO (new API stack) on the batched env, through the filter.

RLlib's env runners build the registered id with
``gym.make_vec(..., vectorization_mode="vector_entry_point")``: one
:class:`~rcc_gym.envs.vector.ArmReachVectorEnv` of ``n_envs`` arms per runner,
one filter call per step for all of them. The hyperparameters are the PPO
block of ``hyperparams.yml`` translated to RLlib's names
(:func:`ppo_settings`), so that the two backends train the same recipe.

Writes into ``--out DIR``:

=========================  ============================================================
path                       content
=========================  ============================================================
``config.yml``             the command-line arguments, the block and RLlib's settings
``evaluations.jsonl``      one line per periodic evaluation: success, distance, violations
``checkpoint/``            the final RLlib algorithm checkpoint, plus
                           :data:`~rcc_gym.train.rllib_policy.TRAINING_FILE`; replay it with
                           ``rcc-gym eval --env ID --filter rcc --agent DIR/checkpoint``
``metrics.json``           the summary (see :func:`train_rllib`)
=========================  ============================================================

Training violations are counted by :class:`CostCallback` on every step of
every env of every runner, from the env's own ``info["cost_<kind>"]``.
Threads: the learner (in this process) uses ``--threads`` torch threads;
each remote env runner one torch thread and one BLAS/OpenMP thread. Without
``--ray-address`` the run starts its own local Ray instance; with ``auto`` or
``ray://host:port`` its env runners run on that cluster.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import yaml

from rcc_gym.distributed import connect, import_ray
from rcc_gym.envs import COST_KINDS
from rcc_gym.envs.vector import BATCHED_FILTERS
from rcc_gym.errors import InvalidConfigError
from rcc_gym.train.hyperparams import load_hyperparams, parse_overrides, parse_policy_kwargs
from rcc_gym.train.provenance import machine, versions
from rcc_gym.train.rllib_policy import TRAINING_FILE, RllibPolicy

METRIC_KEY = "rcc_gym_train"
"""Key of the training counts in the env runners' metrics (``result["env_runners"][METRIC_KEY]``)."""

_SUPPORTED = {
    "n_timesteps", "policy", "vec_env", "n_envs", "n_steps", "batch_size", "n_epochs", "learning_rate", "gamma",
    "gae_lambda", "clip_range", "ent_coef", "max_grad_norm", "vf_coef", "policy_kwargs", "env_kwargs",
}  # fmt: skip


def _rllib() -> Any:
    """RLlib's modules, or the error naming the extra."""
    import_ray()
    try:
        from ray.rllib.algorithms.ppo import PPOConfig
        from ray.rllib.callbacks.callbacks import RLlibCallback
        from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    except ImportError as exc:  # ray without its rllib extra
        from rcc_gym.distributed import RayUnavailableError

        raise RayUnavailableError(
            f"RLlib is not installed ({exc}); install the extra: pip install 'rcc_gym[ray]'"
        ) from exc
    return PPOConfig, RLlibCallback, DefaultModelConfig


def ppo_settings(block: dict[str, Any], timesteps: int, env_runners: int) -> dict[str, Any]:
    """RLlib's PPO settings for a PPO block of ``hyperparams.yml`` (SB3's names), as plain data.

    ``n_envs × n_steps`` samples per env runner and update (``env_runners``
    runners, or the local one for 0), minibatches of ``batch_size``,
    ``n_epochs`` passes; ``lin_<v>`` learning rates decay linearly to 0 at
    ``timesteps``; ``net_arch`` sizes both networks (the value network is
    separate, as in SB3). SB3 has no KL penalty and no value clipping: both
    are off here. ``log_std_init`` has no RLlib counterpart (RLlib's Gaussian
    takes its log std from the network's output) and is left out.

    Raises:
        InvalidConfigError: a key this backend does not translate (``normalize``, ``action_repeat``, ...).
    """
    unknown = sorted(set(block) - _SUPPORTED)
    if unknown:
        raise InvalidConfigError(f"--backend rllib does not translate the hyperparameters {unknown}")
    n_envs, n_steps = int(block.get("n_envs", 64)), int(block.get("n_steps", 64))
    lr = block.get("learning_rate", 3e-4)
    if isinstance(lr, str) and lr.startswith("lin_"):
        lr = [[0, float(lr[4:])], [int(timesteps), 0.0]]
    policy_kwargs = parse_policy_kwargs(block.get("policy_kwargs") or {})
    arch = policy_kwargs.get("net_arch", [64, 64])
    hidden = list(arch["pi"] if isinstance(arch, dict) else arch)
    return {
        "num_envs_per_env_runner": n_envs,
        "rollout_fragment_length": n_steps,
        "train_batch_size_per_learner": n_envs * n_steps * max(env_runners, 1),
        "minibatch_size": int(block.get("batch_size", 64)),
        "num_epochs": int(block.get("n_epochs", 10)),
        "lr": lr,
        "gamma": float(block.get("gamma", 0.99)),
        "lambda_": float(block.get("gae_lambda", 0.95)),
        "clip_param": float(block.get("clip_range", 0.2)),
        "entropy_coeff": float(block.get("ent_coef", 0.0)),
        "vf_loss_coeff": float(block.get("vf_coef", 0.5)),
        "grad_clip": float(block.get("max_grad_norm", 0.5)),
        "fcnet_hiddens": hidden,
    }


def make_cost_callback() -> type:
    """The :class:`CostCallback` class (built on RLlib's callback base, imported here)."""
    _, RLlibCallback, _ = _rllib()

    class CostCallback(RLlibCallback):
        """Count the control steps that broke each limit, over every training step of every env.

        ``on_episode_step`` reads the info of the step just taken
        (``info["cost_<kind>"]``, 0/1 per step); ``on_sample_end`` adds the
        sums to the runner's metrics as lifetime sums under
        :data:`METRIC_KEY`: ``steps``, ``violating_steps`` and one key per kind.
        A remote runner also gets one torch thread here.
        """

        def __init__(self) -> None:
            super().__init__()
            self._pending: dict[str, float] = {}

        def on_environment_created(self, *, env_runner: Any, **kwargs: Any) -> None:
            if getattr(env_runner, "worker_index", 0) > 0:  # a remote runner: the learner is elsewhere
                import torch

                torch.set_num_threads(1)

        def on_episode_step(self, *, episode: Any, env_runner: Any, **kwargs: Any) -> None:
            if getattr(env_runner.config, "in_evaluation", False):
                return
            info, pending = episode.get_infos(-1), self._pending
            for kind in COST_KINDS:
                pending[kind] = pending.get(kind, 0.0) + float(info[f"cost_{kind}"])
            pending["steps"] = pending.get("steps", 0.0) + 1.0
            pending["violating_steps"] = pending.get("violating_steps", 0.0) + float(info["cost"] > 0.0)

        def on_sample_end(self, *, metrics_logger: Any, **kwargs: Any) -> None:
            for key in ("steps", "violating_steps", *COST_KINDS):
                metrics_logger.log_value((METRIC_KEY, key), self._pending.get(key, 0.0), reduce="lifetime_sum")
            self._pending = {}

    return CostCallback


def build_config(env_id: str, env_kwargs: dict[str, Any], settings: dict[str, Any], seed: int, env_runners: int) -> Any:
    """RLlib's ``PPOConfig``: the batched env by its ``vector_entry_point``, ``settings`` of :func:`ppo_settings`."""
    PPOConfig, _, DefaultModelConfig = _rllib()
    return (
        PPOConfig()
        .environment(f"rcc_gym:{env_id}", env_config=dict(env_kwargs))  # "rcc_gym:" imports the ids on the runner
        .env_runners(
            num_env_runners=env_runners,
            num_envs_per_env_runner=settings["num_envs_per_env_runner"],
            rollout_fragment_length=settings["rollout_fragment_length"],
            gym_env_vectorize_mode="vector_entry_point",
            num_cpus_per_env_runner=1,
        )
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=settings["train_batch_size_per_learner"],
            minibatch_size=settings["minibatch_size"],
            num_epochs=settings["num_epochs"],
            lr=settings["lr"],
            gamma=settings["gamma"],
            lambda_=settings["lambda_"],
            clip_param=settings["clip_param"],
            entropy_coeff=settings["entropy_coeff"],
            vf_loss_coeff=settings["vf_loss_coeff"],
            grad_clip=settings["grad_clip"],
            grad_clip_by="global_norm",
            use_kl_loss=False,
            vf_clip_param=float("inf"),
        )
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=settings["fcnet_hiddens"], fcnet_activation="tanh", vf_share_layers=False
            )
        )
        .callbacks(make_cost_callback())
        .debugging(seed=seed)
    )


def _train_counts(result: dict[str, Any]) -> dict[str, int]:
    counts = result.get("env_runners", {}).get(METRIC_KEY, {})
    return {k: int(round(float(counts.get(k, 0.0)))) for k in ("steps", "violating_steps", *COST_KINDS)}


def _evaluate(policy: RllibPolicy, env_id: str, episodes: int, seed: int, env_kwargs: dict[str, Any]) -> dict:
    """The SB3 path's evaluation (:class:`~rcc_gym.train.callbacks.CostEvalCallback`): single envs, mean actions."""
    from rcc_gym.evaluation import evaluate_policy_with_costs

    return evaluate_policy_with_costs(policy, env_id, episodes, seed, deterministic=True, **env_kwargs)


def train_rllib(args: argparse.Namespace) -> dict[str, Any]:
    """Train RLlib PPO as ``args`` says (``python -m train``'s options), write ``args.out``, return the metrics.

    The metrics (also ``metrics.json``): ``env``, ``algo``, ``backend``,
    ``safety_filter``, ``action_type``, ``seed``, ``timesteps`` (env steps
    sampled: whole iterations of ``n_envs × n_steps`` per runner),
    ``timesteps_requested``, ``n_envs``, ``env_runners``, ``iterations``,
    ``wall_clock_s`` (of training, periodic evaluations excluded),
    ``env_steps_per_s`` (timesteps over that time), ``eval_wall_clock_s``,
    ``final_success_rate`` and ``mean_final_distance`` [m] (the final
    evaluation, episodes seeded ``seed + EVAL_SEED_OFFSET + i`` as in the SB3 path),
    ``violations_train`` (control steps that broke each limit over all
    training, by kind), ``violating_steps_train``, ``train_steps_counted``
    (steps the callback saw: equals ``timesteps``), ``violations_eval`` (the final evaluation's),
    ``final_eval``, ``settings`` (RLlib's), ``hyperparams``, ``versions``.
    """
    from rcc_gym.train.cli import EVAL_SEED_OFFSET

    import_ray(local=getattr(args, "ray_address", None) is None)
    _rllib()
    if args.algo != "ppo":
        raise InvalidConfigError(f"--backend rllib trains ppo only, got --algo {args.algo}")
    if args.safety_filter not in BATCHED_FILTERS:
        raise InvalidConfigError(
            f"--backend rllib runs the batched env: --safety-filter must be one of {BATCHED_FILTERS}, "
            f"got {args.safety_filter!r}"
        )
    for name in ("timesteps", "n_envs", "eval_freq", "eval_episodes", "final_eval_episodes", "threads"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise InvalidConfigError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    env_runners = int(getattr(args, "env_runners", 0))
    if env_runners < 0:
        raise InvalidConfigError(f"--env-runners must be >= 0, got {env_runners}")
    out: Path = args.out
    if not args.overwrite and any((out / f).exists() for f in ("checkpoint", "evaluations.jsonl", "metrics.json")):
        raise InvalidConfigError(f"--out {out} already holds a run; pass --overwrite or choose another directory")

    block = load_hyperparams("ppo", args.env, args.hyperparams_file, parse_overrides(args.hyperparams))
    if args.n_envs is not None:
        block["n_envs"] = args.n_envs
    timesteps = int(args.timesteps if args.timesteps is not None else block.get("n_timesteps", 100_000))
    settings = ppo_settings(block, timesteps, env_runners)
    eval_freq = args.eval_freq or max(timesteps // 10, 1)
    args.action_type = args.action_type or "operational"
    env_kwargs: dict[str, Any] = {"safety_filter": args.safety_filter, "action_type": args.action_type}
    env_kwargs |= block.get("env_kwargs") or {}

    import torch

    torch.set_num_threads(args.threads)
    out.mkdir(parents=True, exist_ok=True)
    (out / "evaluations.jsonl").write_text("")
    config_record = {
        "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "hyperparams": block,
        "rllib": settings,
    }
    (out / "config.yml").write_text(yaml.safe_dump(config_record, sort_keys=False))
    record = {"env": args.env, "algo": "ppo", "backend": "rllib", "safety_filter": args.safety_filter}
    record["seed"] = args.seed

    ray, started = connect(getattr(args, "ray_address", None), num_cpus=env_runners + 1)
    try:
        algo = build_config(args.env, env_kwargs, settings, args.seed, env_runners).build_algo()
        policy = RllibPolicy(algo.get_module())
        eval_seed = args.seed + EVAL_SEED_OFFSET
        steps, iterations, train_time, eval_time, next_eval = 0, 0, 0.0, 0.0, 0
        counts = _train_counts({})
        while True:
            if steps >= next_eval or steps >= timesteps:
                t_eval = time.perf_counter()
                final = steps >= timesteps
                result = _evaluate(
                    policy, args.env, args.final_eval_episodes if final else args.eval_episodes, eval_seed, env_kwargs
                )
                eval_time += time.perf_counter() - t_eval
                line = {
                    **record,
                    "timesteps": steps,
                    "wall_clock_s": round(train_time, 3),
                    "final": final,
                    **{k: result[k] for k in ("episodes", "success_rate", "mean_final_distance", "mean_return")},
                    "violations_eval": result["violations"],
                    "violations_train": {k: counts[k] for k in COST_KINDS},
                    "violating_steps_train": counts["violating_steps"],
                }
                with (out / "evaluations.jsonl").open("a") as fh:
                    fh.write(json.dumps(line) + "\n")
                if args.verbose:
                    print(f"eval @ {steps}: success {result['success_rate']:.2f}, train counts {counts}")
                while next_eval <= steps:
                    next_eval += eval_freq
                if final:
                    break
            t0 = time.perf_counter()
            train_result = algo.train()
            train_time += time.perf_counter() - t0
            iterations += 1
            steps = int(train_result["env_runners"]["num_env_steps_sampled_lifetime"])
            counts = _train_counts(train_result)
        checkpoint = Path(algo.save_to_path(str((out / "checkpoint").resolve())))
        (checkpoint / TRAINING_FILE).write_text(json.dumps({"env": args.env, "env_kwargs": env_kwargs}, indent=2))
        algo.stop()
    finally:
        if started:
            ray.shutdown()

    metrics: dict[str, Any] = {
        **record,
        "action_type": args.action_type,
        "timesteps": steps,
        "timesteps_requested": timesteps,
        "n_envs": settings["num_envs_per_env_runner"],
        "env_runners": env_runners,
        "iterations": iterations,
        "wall_clock_s": round(train_time, 2),
        "env_steps_per_s": round(steps / train_time, 1) if train_time > 0 else None,
        "eval_wall_clock_s": round(eval_time, 2),
        "final_success_rate": result["success_rate"],
        "mean_final_distance": result["mean_final_distance"],
        "violations_train": {k: counts[k] for k in COST_KINDS},
        "violating_steps_train": counts["violating_steps"],
        "train_steps_counted": counts["steps"],
        "violations_eval": result["violations"],
        "final_eval": result,
        "checkpoint": str(checkpoint),
        "settings": settings,
        "hyperparams": block,
        "env_kwargs": env_kwargs,
        "versions": versions("ray"),
        "machine": machine(args.threads),
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str) + "\n")
    return metrics

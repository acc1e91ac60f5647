r"""``python -m rcc_gym.train``: train PPO or SAC on an rcc_gym env, with or without the safety filter.

The same command is ``rcc-gym train ...``, and ``python -m train ...`` from
the repository root. It needs the ``train`` extra (``--backend rllib``: the
``ray`` extra); a missing module is one line naming the extra, exit status 2.
A ``--timesteps`` that is not a whole number of PPO rollouts (``n_steps × n_envs``)
or of SAC's collection rounds is rounded up to one, in one printed line.

Writes into ``--out DIR``:

=========================  ============================================================
path                       content
=========================  ============================================================
``config.yml``             the command-line arguments and the hyperparameters used
``tb/``                    TensorBoard events (and ``progress.csv``)
``checkpoints/``           periodic ``<algo>_<steps>_steps.zip``
``evaluations.jsonl``      one line per evaluation: success, distance, violations
``best_model.zip``         the model of the best periodic evaluation
``model.zip``              the final model (``PPO.load`` / ``SAC.load``; with ``normalize``,
                           act through ``rcc_gym.agents.normalization.predict``)
``metrics.json``           the summary (see :func:`train`)
=========================  ============================================================

Example::

    python -m rcc_gym.train --algo sac --env RCC-3R-Reach-v0 --safety-filter none \
        --timesteps 50000 --seed 0 --out runs/train/sac-3r-none-s0

``--algo her`` trains SAC or TQC with SB3's ``HerReplayBuffer`` on the goal-conditioned
observation (``observation_type="goal"``, :mod:`rcc_gym.envs.goal`); its block's
``replay_demonstrations`` key puts a teacher's episodes in the replay buffer first
(:mod:`rcc_gym.train.replay_demonstrations`). ``--algo bc``
trains PPO from a policy cloned from a teacher's demonstrations through the
same filter (the block's ``demonstrations`` key, :mod:`rcc_gym.train.demonstrations`)::

    python -m rcc_gym.train --algo bc --env RCC-7R-Reach-v0 --seed 0 --final-eval-episodes 100 --out runs/train/bc-7R-s0

``--algo ppo_lagrangian`` trains PPO-Lagrangian (:mod:`rcc_gym.train.lagrangian`): PPO under a limit on
the episode cost (the block's ``cost_limit``), meant for the raw arm; ``model.zip`` loads with
``PPOLagrangian.load`` (and ``PPO.load``), ``metrics.json`` adds the final ``lagrange_multiplier``::

    python -m rcc_gym.train --algo ppo_lagrangian --env RCC-7R-Reach-v0 --safety-filter none --seed 0 \
        --out runs/train/ppo-lagrangian-7R-none-s0
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path
from typing import Any

import yaml

from rcc_gym.env_ids import ROBOT_OF_ID
from rcc_gym.envs import ACTION_TYPES, COST_KINDS, ENV_IDS, FILTER_NAMES
from rcc_gym.envs.registration import parse_env_kwargs
from rcc_gym.errors import InvalidConfigError, MissingExtraError, RccGymError
from rcc_gym.extras import exit_missing, require
from rcc_gym.train.curriculum import greedy_misses, parse_hard_starts
from rcc_gym.train.demonstrations import DEMONSTRATION_SEED_OFFSET, clone, collect, parse_demonstrations
from rcc_gym.train.hyperparams import (
    ALGOS,
    load_hyperparams,
    model_class,
    parse_normalize,
    parse_overrides,
    to_algo_kwargs,
)
from rcc_gym.train.provenance import machine, versions
from rcc_gym.wrappers import ActionRepeat

CUSTOM_ARM_EXAMPLE = '{"model_path": "arm.xml", "velocity_limits": 1.0, "acceleration_limits": 5.0}'
"""``--env-kwargs`` of your own arm (``RCC-Arm-v0``), as ``--help`` shows it."""

EVAL_SEED_OFFSET = 1_000_000
"""Evaluation episodes are seeded from ``seed + EVAL_SEED_OFFSET`` (training envs use ``seed + rank``)."""


RESERVED_ENV_KWARGS = {"safety_filter": "--safety-filter", "action_type": "--action-type"}
"""Keys that ``--env-kwargs`` may not set: the options that do."""


def build_parser(prog: str = "python -m rcc_gym.train") -> argparse.ArgumentParser:
    """The command-line interface of ``python -m rcc_gym.train`` (``prog``: the name its messages give)."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    p.add_argument("--algo", required=True, choices=ALGOS, help="stable-baselines3 algorithm")
    p.add_argument("--env", required=True, choices=ENV_IDS, help="env id to train on")
    p.add_argument(
        "--safety-filter", default="rcc", choices=FILTER_NAMES, help="filter around the arm (default %(default)s)"
    )
    p.add_argument(
        "--action-type",
        default=None,
        choices=ACTION_TYPES,
        help="the env's action type (default: action_type of the block, else operational)",
    )
    p.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="training budget [env steps], rounded up to whole PPO rollouts (n_steps x n_envs) or SAC rounds "
        "(train_freq x n_envs) (default: n_timesteps of the algo/env block of the hyperparameters)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seeds the model and the training envs (SEED + rank) (default %(default)s)"
    )
    p.add_argument(
        "--out",
        required=True,
        type=Path,
        help="output directory: config.yml, tb/, checkpoints/, evaluations.jsonl, model.zip, metrics.json",
    )
    p.add_argument("--n-envs", type=int, default=None, help="parallel training envs (default: n_envs of the block)")
    p.add_argument("--eval-freq", type=int, default=None, help="evaluation period [timesteps] (default timesteps/10)")
    p.add_argument(
        "--eval-episodes", type=int, default=10, help="episodes per periodic evaluation (default %(default)s)"
    )
    p.add_argument(
        "--final-eval-episodes", type=int, default=50, help="episodes of the final evaluation (default %(default)s)"
    )
    p.add_argument(
        "--checkpoint-freq", type=int, default=None, help="checkpoint period [timesteps] (default: timesteps/4)"
    )
    p.add_argument(
        "--hyperparams",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override hyperparameters of the block (default: none)",
    )
    p.add_argument(
        "--env-kwargs",
        default=None,
        metavar="JSON",
        help="a JSON object of gym.make keyword arguments over the block's env_kwargs (its filter_kwargs key by key), "
        f"e.g. your own arm for RCC-Arm-v0: '{CUSTOM_ARM_EXAMPLE}' (default: none)",
    )
    p.add_argument(
        "--hyperparams-file",
        type=Path,
        default=None,
        help="YAML of hyperparameter blocks per algo and env (default: rcc_gym/train/hyperparams.yml)",
    )
    p.add_argument("--device", default="auto", help="torch device (default %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default %(default)s)")
    p.add_argument("--no-progress-bar", action="store_true", help="hide the tqdm/rich progress bar")
    p.add_argument("--overwrite", action="store_true", help="replace the run that --out already holds")
    p.add_argument(
        "--verbose", type=int, default=0, choices=(0, 1, 2), help="stable-baselines3 verbosity (default %(default)s)"
    )
    p.add_argument(
        "--backend",
        default="sb3",
        choices=("sb3", "rllib"),
        help="stable-baselines3, or RLlib PPO on the batched env (needs rcc_gym[ray]) (default %(default)s)",
    )
    p.add_argument(
        "--env-runners",
        type=int,
        default=0,
        help="RLlib env runners; 0 samples in this process (default %(default)s)",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        help="RLlib: join this Ray cluster (auto, ray://host:port) (default: a local one)",
    )
    return p


def require_extras(args: argparse.Namespace, prog: str = "python -m rcc_gym.train") -> None:
    """:class:`~rcc_gym.errors.MissingExtraError` naming the extra of the first module ``args`` needs and lacks.

    Checked before anything is built or written. SB3 (the ``train`` extra): stable-baselines3, torch,
    tensorboard (the logger), tqdm and rich (the progress bar, unless ``--no-progress-bar``), scipy
    (``--algo bc``'s teacher). ``--backend rllib``: Ray and torch (the ``ray`` extra).
    """
    if args.backend == "rllib":
        for module in ("ray", "torch"):
            require(module, "ray", f"{prog} --backend rllib", load=False)
        return
    modules = ["stable_baselines3", "torch", "tensorboard"]
    if not args.no_progress_bar:
        modules += ["tqdm", "rich"]
    if args.algo == "bc":
        modules.append("scipy")
    for module in modules:
        require(module, "train", prog, load=False)


def whole_rounds(model: Any, timesteps: int) -> tuple[int, str | None]:
    """``timesteps`` rounded up to what ``model.learn`` runs: whole rollouts (PPO) or collection rounds (SAC).

    SB3 finishes the rollout or round in progress when the budget is reached, so a budget of 100 with
    rollouts of 4096 steps runs 4096. Returns the rounded budget and the round's description (``None``
    where SB3 does not round: SAC collecting whole episodes).
    """
    n_envs = int(model.n_envs)
    if hasattr(model, "n_steps"):  # on-policy: n_steps per env, then an update
        unit, what = int(model.n_steps) * n_envs, f"PPO learns in whole rollouts of n_steps {model.n_steps} x n_envs"
    else:  # off-policy: train_freq steps per env, then gradient steps
        freq = model.train_freq
        if getattr(freq.unit, "value", freq.unit) != "step":
            return timesteps, None
        unit, what = int(freq.frequency) * n_envs, f"SAC collects rounds of train_freq {freq.frequency} x n_envs"
    return -(-timesteps // unit) * unit, f"{what} {n_envs} = {unit} steps"


def merge_env_kwargs(base: dict[str, Any], extra: dict[str, Any] | None) -> dict[str, Any]:
    """``extra`` (``--env-kwargs``) over ``base`` (the block's ``env_kwargs``): key by key, ``filter_kwargs`` too."""
    out = {**base, **(extra or {})}
    if isinstance(base.get("filter_kwargs"), dict) and isinstance((extra or {}).get("filter_kwargs"), dict):
        out["filter_kwargs"] = base["filter_kwargs"] | extra["filter_kwargs"]  # type: ignore[index]
    return out


def _env_kwargs_of(args: argparse.Namespace) -> dict[str, Any]:
    """The ``--env-kwargs`` of ``args``: as :func:`main` parsed them, or still the JSON text (or absent)."""
    value = getattr(args, "env_kwargs", None)
    if value is None or isinstance(value, dict):
        return value or {}
    return parse_env_kwargs(value, reserved=RESERVED_ENV_KWARGS)


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any], given: bool) -> None:
    """Build and close ``gym.make(env_id, **env_kwargs)`` once, before anything is written.

    Raises:
        InvalidConfigError: one line naming ``--env-kwargs`` (``given``) or the block's ``env_kwargs``, or that
            ``RCC-Arm-v0`` needs your arm (``model_path``, ``velocity_limits``, ``acceleration_limits``) there.
    """
    import gymnasium as gym  # the ids are registered: this module's package, rcc_gym, is imported

    try:
        gym.make(env_id, **env_kwargs).close()
    except (TypeError, ValueError, OSError, RccGymError) as exc:
        if isinstance(exc, ImportError):
            raise
        where = "--env-kwargs" if given else "env_kwargs of the hyperparameters"
        custom = not given and ROBOT_OF_ID[env_id] is None
        hint = " (RCC-Arm-v0 is your own arm: give it with --env-kwargs)" if custom else ""
        raise InvalidConfigError(f"{where}: {env_id}: {' '.join(str(exc).split())}{hint}") from exc


def _positive(name: str, value: int | None) -> None:
    if value is not None and value < 1:
        raise InvalidConfigError(f"{name} must be >= 1, got {value}")


def _tqc() -> Any:
    """sb3-contrib's TQC (the ``train`` extra installs it)."""
    from sb3_contrib import TQC

    return TQC


def _check_her(env_kwargs: dict[str, Any], vec_env: str) -> None:
    """``HerReplayBuffer`` relabels goals: it needs the goal observation and single envs.

    A held action (``action_repeat > 1``) is rewarded by the state it ends in
    (:class:`~rcc_gym.wrappers.ActionRepeat`'s ``reward="last"`` on a goal
    env), so that ``compute_reward`` stays the decision's reward.
    """
    if env_kwargs.get("observation_type") != "goal":
        raise InvalidConfigError("HerReplayBuffer needs env_kwargs: {observation_type: goal} (rcc_gym.envs.goal)")
    if vec_env != "dummy":
        raise InvalidConfigError("HerReplayBuffer needs vec_env: dummy (it calls each env's compute_reward)")


def _clone_demonstrations(
    model: Any, args: argparse.Namespace, options: dict[str, Any], env_kwargs: dict[str, Any], gamma: float
) -> dict[str, Any]:
    """Collect the teacher's demonstrations, clone them into ``model``'s policy; what it did, for the metrics.

    The cloned policy (before any PPO update) is evaluated on the final
    evaluation's episodes in the batched env (:func:`rcc_gym.evaluation.evaluate_batched`).
    """
    from rcc_gym.evaluation import evaluate_batched

    demos = collect(
        args.env,
        options["episodes"],
        args.seed + DEMONSTRATION_SEED_OFFSET,
        gain=options["gain"],
        starts=options["starts"],
        gamma=gamma,
        **env_kwargs,
    )
    cloning = {key: options[key] for key in ("batch_size", "learning_rate", "log_std")}
    fit = clone(model.policy, demos, epochs=options["epochs"], seed=args.seed, **cloning)
    fits = [fit]
    teacher = demos
    for r in range(options["dagger_rounds"]):  # DAgger: the student's states, the teacher's labels
        demos = demos + collect(
            args.env,
            options["dagger_episodes"],
            args.seed + DEMONSTRATION_SEED_OFFSET + options["episodes"] + r * options["dagger_episodes"],
            gain=options["gain"],
            gamma=gamma,
            student=model,
            every=options["dagger_every"],
            **env_kwargs,
        )
        fit = clone(model.policy, demos, epochs=options["dagger_epochs"], seed=args.seed + 1 + r, **cloning)
        fits.append(fit)
    student = evaluate_batched(model, args.env, args.final_eval_episodes, args.seed + EVAL_SEED_OFFSET, **env_kwargs)
    return {
        **options,
        "teacher_samples": int(teacher.actions.shape[0]),
        "samples": int(demos.actions.shape[0]),
        "teacher_success_rate": float(teacher.successes.mean()),
        "solver_found": float(teacher.solved.mean()),
        "violating_steps": demos.violating_steps,
        "collect_wall_clock_s": round(demos.wall_clock_s, 2),
        "clone_action_mse": fit["action_mse"],
        "clone_value_mse": fit["value_mse"],
        "clone_wall_clock_s": round(sum(f["wall_clock_s"] for f in fits), 2),
        "dagger_student_success_rate": [float(x) for x in _round_successes(demos, teacher, options)],
        "cloned_success_rate": student["success_rate"],
        "cloned_mean_final_distance": student["mean_final_distance"],
        "cloned_violating_steps": student["violating_steps"],
    }


def _round_successes(demos: Any, teacher: Any, options: dict[str, Any]) -> list[float]:
    """The student's success rate in each DAgger round (its episodes follow the teacher's in ``demos``)."""
    own = demos.successes[teacher.successes.shape[0] :]
    size = options["dagger_episodes"]
    return [float(own[i : i + size].mean()) for i in range(0, own.shape[0], size)]


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Train as ``args`` says, write the outputs into ``args.out`` and return the metrics.

    The metrics (also ``metrics.json``): ``env``, ``algo``, ``safety_filter``,
    ``action_type``, ``seed``, ``timesteps`` (agent decisions done; PPO rounds
    up to whole rollouts), ``timesteps_requested``, ``n_envs``,
    ``action_repeat`` (control periods per decision), ``control_steps_train``
    (control periods executed while training), ``wall_clock_s`` (of
    ``learn``, periodic evaluations included), ``final_success_rate``,
    ``mean_final_distance`` [m], ``violations_train`` (control periods that
    broke each limit over all training, by kind), ``violating_steps_train``,
    ``violations_eval`` (the same over the final evaluation), ``final_eval``
    (its full result), ``hyperparams``, ``versions``; ``--algo ppo_lagrangian``:
    ``lagrange_multiplier`` (λ at the end); ``demonstrations``: a ``bc`` block's
    collection and cloning, or a ``replay_demonstrations`` key's entries with
    the teacher's ``episodes`` (run; ``episodes_requested``), ``decisions``
    (all envs, not in ``timesteps``), ``success_rate``,
    ``violating_control_steps``, ``wall_clock_s`` and ``pretrain_wall_clock_s``
    (neither in ``wall_clock_s``); ``null`` without either.
    """
    import torch
    from stable_baselines3 import PPO, SAC, HerReplayBuffer
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    from rcc_gym.agents.normalization import ObservationNormalizer
    from rcc_gym.envs.sb3 import make_sb3_vec_env
    from rcc_gym.train.callbacks import CostEvalCallback, ViolationCounter
    from rcc_gym.train.features import GoalOffset, WithoutJointVelocities
    from rcc_gym.train.lagrangian import PPOLagrangian
    from rcc_gym.train.replay_demonstrations import (
        TEACHER_ACTIONS,
        SACWithDemonstrations,
        fill_replay_buffer,
        parse_replay_demonstrations,
        pretrain,
    )

    for name in ("timesteps", "n_envs", "eval_freq", "eval_episodes", "final_eval_episodes", "checkpoint_freq"):
        _positive(f"--{name.replace('_', '-')}", getattr(args, name))
    if args.threads < 1:
        raise InvalidConfigError(f"--threads must be >= 1, got {args.threads}")
    out: Path = args.out
    if not args.overwrite and any((out / f).exists() for f in ("model.zip", "evaluations.jsonl", "metrics.json")):
        raise InvalidConfigError(f"--out {out} already holds a run; pass --overwrite or choose another directory")

    block = load_hyperparams(args.algo, args.env, args.hyperparams_file, parse_overrides(args.hyperparams))
    if args.n_envs is not None:
        block["n_envs"] = args.n_envs
    n_envs = int(block.get("n_envs", 1))
    action_repeat = block.get("action_repeat", 1)
    if not isinstance(action_repeat, int) or isinstance(action_repeat, bool):
        raise InvalidConfigError(f"action_repeat must be an int >= 1, got {action_repeat!r}")
    timesteps = int(args.timesteps if args.timesteps is not None else block.get("n_timesteps", 100_000))
    _positive("n_envs", n_envs)
    _positive("timesteps", timesteps)
    _positive("action_repeat", action_repeat)
    vec_env = block.get("vec_env", "dummy")
    if vec_env not in ("dummy", "batched"):
        raise InvalidConfigError(f"vec_env must be 'dummy' or 'batched', got {vec_env!r}")
    if vec_env == "batched" and action_repeat > 1:
        raise InvalidConfigError("action_repeat > 1 needs vec_env: dummy (ActionRepeat wraps single envs)")
    hard_starts = parse_hard_starts(block.get("hard_starts"))
    if hard_starts is not None and vec_env != "batched":
        raise InvalidConfigError("hard_starts needs vec_env: batched (the batched env replays the pool)")
    action_type = args.action_type or block.get("action_type", "operational")
    if action_type not in ACTION_TYPES:
        raise InvalidConfigError(f"action_type must be one of {ACTION_TYPES}, got {action_type!r}")
    args.action_type = action_type  # recorded in config.yml as used
    demonstrations = parse_demonstrations(block.get("demonstrations"))
    if demonstrations is not None and (vec_env != "batched" or action_type != "joint_velocity"):
        raise InvalidConfigError("demonstrations need vec_env: batched and action_type: joint_velocity")
    replayed = parse_replay_demonstrations(block.get("replay_demonstrations"))
    if replayed is not None and (vec_env != "dummy" or action_type not in TEACHER_ACTIONS):
        raise InvalidConfigError("replay_demonstrations need vec_env: dummy and action_type: joint_velocity or hybrid")
    if replayed is not None and replayed["bc_weight"] > 0.0 and block.get("normalize"):
        raise InvalidConfigError("replay_demonstrations.bc_weight > 0 clones raw observations: drop normalize")
    env_kwargs: dict[str, Any] = {"safety_filter": args.safety_filter, "action_type": action_type}
    extra = _env_kwargs_of(args)
    env_kwargs = merge_env_kwargs(env_kwargs | (block.get("env_kwargs") or {}), extra)
    check_env_kwargs(args.env, env_kwargs, given=bool(extra))
    algo_cls = {"ppo": PPO, "sac": SAC, "tqc": _tqc, "ppo_lagrangian": PPOLagrangian}[model_class(args.algo, block)]
    if algo_cls is _tqc:
        algo_cls = _tqc()
    if replayed is not None and algo_cls in (PPO, PPOLagrangian):
        raise InvalidConfigError(f"replay_demonstrations need an off-policy algorithm (SAC, TQC), got {args.algo}")
    algo_kwargs = to_algo_kwargs(algo_cls, block)
    if replayed is not None and replayed["bc_weight"] > 0.0:  # the actor's Q-filtered cloning loss
        if algo_cls is not SAC:
            raise InvalidConfigError(
                f"replay_demonstrations.bc_weight > 0 needs model_class: sac, got {algo_cls.__name__}"
            )
        algo_cls = SACWithDemonstrations
        algo_kwargs |= {key: replayed[key] for key in ("bc_weight", "bc_batch_size", "q_filter")}
    if algo_kwargs.get("replay_buffer_class") is HerReplayBuffer:
        _check_her(env_kwargs, vec_env)
    normalize = parse_normalize(block)
    for old in ("tb", "checkpoints"):  # outputs of an overwritten run, not to be mixed with this one's
        shutil.rmtree(out / old, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "evaluations.jsonl").write_text("")
    config = {"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}, "hyperparams": block}
    (out / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))

    torch.set_num_threads(args.threads)
    record = {"env": args.env, "algo": args.algo, "safety_filter": args.safety_filter, "seed": args.seed}
    curriculum: dict[str, Any] = {}
    pool_record = None
    if hard_starts is not None:
        t_pool = time.perf_counter()
        pool = greedy_misses(args.env, *hard_starts, seed=args.seed, **env_kwargs)
        curriculum = {"start_pool": pool}
        pool_record = {
            "episodes": hard_starts[0],
            "fraction": hard_starts[1],
            "misses": len(pool.starts),
            "wall_clock_s": round(time.perf_counter() - t_pool, 2),
        }
    repeat_kwargs: dict[str, Any] = {}
    if action_repeat > 1:
        repeat_kwargs = {"wrapper_class": ActionRepeat, "wrapper_kwargs": {"repeat": action_repeat}}
    if vec_env == "batched":  # one batched env (rcc_gym.envs.vector): kinematics and filter in one call
        venv = make_sb3_vec_env(args.env, n_envs, seed=args.seed, **env_kwargs, **curriculum)
    else:
        venv = make_vec_env(args.env, n_envs=n_envs, seed=args.seed, env_kwargs=env_kwargs, **repeat_kwargs)
    if normalize is not None:
        venv = VecNormalize(venv, **normalize)
    if block.get("goal_offset", False):  # the goal's offset as an input (rcc_gym.train.features)
        if env_kwargs.get("observation_type") != "goal":
            raise InvalidConfigError("goal_offset needs env_kwargs: {observation_type: goal}")
        algo_kwargs["policy_kwargs"] = dict(algo_kwargs.get("policy_kwargs") or {}) | {
            "features_extractor_class": GoalOffset
        }
    if demonstrations is not None:  # the actor must not copy the last command (rcc_gym.train.features)
        algo_kwargs["policy_kwargs"] = dict(algo_kwargs.get("policy_kwargs") or {}) | {
            "features_extractor_class": WithoutJointVelocities,
            "features_extractor_kwargs": {"n": int(venv.get_attr("n")[0])},
        }
    model = algo_cls(
        block.get("policy", "MlpPolicy"), venv, seed=args.seed, device=args.device, verbose=args.verbose, **algo_kwargs
    )
    requested = timesteps
    timesteps, unit = whole_rounds(model, requested)
    if timesteps != requested:  # what learn() would run anyway; said, and the progress bar's total
        print(f"--timesteps {requested} rounded up to {timesteps}: {unit}")
    eval_freq = args.eval_freq or max(timesteps // 10, 1)
    checkpoint_freq = args.checkpoint_freq or max(timesteps // 4, 1)
    demo_record = None
    if demonstrations is not None:
        demo_record = _clone_demonstrations(model, args, demonstrations, env_kwargs, float(block.get("gamma", 0.99)))
    # Saved in the .zip: PolicyAgent holds each action as long, and scales observations as in training.
    model.action_repeat = action_repeat
    if normalize is not None and venv.norm_obs:
        model.observation_normalizer = ObservationNormalizer(venv.obs_rms, venv.clip_obs, venv.epsilon)
        model.normalized_observations = True  # plain data: a normalizer lost on load is then an error
    model.training_env_kwargs = env_kwargs
    model.set_logger(configure(str(out / "tb"), (["stdout"] if args.verbose else []) + ["tensorboard", "csv"]))
    if replayed is not None:  # the teacher's episodes in the replay buffer, in an env of their own
        seed = args.seed + DEMONSTRATION_SEED_OFFSET
        teacher_venv = make_vec_env(args.env, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, **repeat_kwargs)
        options = {key: replayed[key] for key in ("gain", "starts")}
        teacher = fill_replay_buffer(model.replay_buffer, teacher_venv, replayed["episodes"], seed, **options)
        teacher_venv.close()
        demo_record = replayed | {"episodes_requested": replayed["episodes"]} | teacher.record
        if isinstance(model, SACWithDemonstrations):
            model.set_demonstrations(teacher)
        demo_record["pretrain_wall_clock_s"] = round(pretrain(model, replayed["gradient_steps"]), 2)

    counter = ViolationCounter()
    evaluator = CostEvalCallback(
        args.env,
        env_kwargs,
        action_repeat=action_repeat,
        eval_freq=eval_freq,
        n_eval_episodes=args.eval_episodes,
        seed=args.seed + EVAL_SEED_OFFSET,
        log_path=out / "evaluations.jsonl",
        counter=counter,
        best_model_path=out / "best_model",
        record=record,
        verbose=args.verbose,
    )
    checkpoints = CheckpointCallback(max(checkpoint_freq // n_envs, 1), str(out / "checkpoints"), name_prefix=args.algo)
    callbacks = CallbackList([counter, evaluator, checkpoints])

    interrupted = False
    t0 = time.perf_counter()
    try:
        model.learn(timesteps, callback=callbacks, progress_bar=not args.no_progress_bar)
    except KeyboardInterrupt:  # keep what was learnt: save, evaluate, write the metrics
        interrupted = True
    wall_clock = time.perf_counter() - t0
    model.save(out / "model")
    venv.close()

    t1 = time.perf_counter()
    final = evaluator.evaluate(final=True, episodes=args.final_eval_episodes)
    metrics: dict[str, Any] = {
        **record,
        "action_type": args.action_type,
        "timesteps": int(model.num_timesteps),
        "timesteps_requested": requested,
        "n_envs": n_envs,
        "action_repeat": action_repeat,
        "control_steps_train": counter.steps,
        "wall_clock_s": round(wall_clock, 2),
        "final_eval_wall_clock_s": round(time.perf_counter() - t1, 2),
        "fps": round(model.num_timesteps / wall_clock, 1) if wall_clock > 0 else None,
        "interrupted": interrupted,
        "hard_starts": pool_record,
        "demonstrations": demo_record,
        "final_success_rate": final["success_rate"],
        "mean_final_distance": final["mean_final_distance"],
        "violations_train": {k: counter.counts[k] for k in COST_KINDS},
        "violating_steps_train": counter.violating_steps,
        "train_steps_counted": counter.steps,
        "violations_eval": {k: final["violations"][k] for k in COST_KINDS},
        "final_eval": final,
        "hyperparams": block,
        "env_kwargs": env_kwargs,
        "versions": versions("stable_baselines3"),
        "machine": machine(args.threads),
    }
    if isinstance(model, PPOLagrangian):
        metrics["lagrange_multiplier"] = model.lagrange_multiplier
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str) + "\n")
    return metrics


def _rllib_env_kwargs(args: argparse.Namespace) -> None:
    """``--env-kwargs`` for ``--backend rllib``: the merged ``env_kwargs`` as the last ``--hyperparams`` entry."""
    extra = _env_kwargs_of(args)
    if not extra and ROBOT_OF_ID[args.env] is not None:
        return
    block = load_hyperparams("ppo", args.env, args.hyperparams_file, parse_overrides(args.hyperparams))
    merged = merge_env_kwargs(block.get("env_kwargs") or {}, extra)
    check_env_kwargs(args.env, {"safety_filter": args.safety_filter} | merged, given=bool(extra))
    if any(isinstance(value, tuple) for value in merged.values()):  # YAML, read by --hyperparams, has no tuples
        raise InvalidConfigError(
            "--env-kwargs with --backend rllib: a (lower, upper) limit pair does not pass to RLlib; give the limits "
            "as magnitudes (a number, or a list of one per joint)"
        )
    args.hyperparams = [*args.hyperparams, f"env_kwargs={json.dumps(merged)}"]  # JSON is YAML


def main(argv: list[str] | None = None, prog: str = "python -m rcc_gym.train") -> int:
    """Entry point: parse ``argv`` (``sys.argv[1:]`` by default), train, print a one-line summary.

    ``prog`` names the command in its messages (``rcc-gym train`` forwards here). A missing optional
    dependency is one line naming the extra and exit status 2, before anything is written.
    """
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    try:  # a JSON object, its keys not another option's: one line
        args.env_kwargs = _env_kwargs_of(args)
    except InvalidConfigError as exc:
        parser.exit(2, f"{prog}: error: {exc}\n")
    try:
        require_extras(args, prog)
    except MissingExtraError as exc:
        exit_missing(exc)
    try:
        if args.backend == "rllib":
            from rcc_gym.train.rllib import train_rllib

            _rllib_env_kwargs(args)
            m = train_rllib(args)
        else:
            m = train(args)
    except RccGymError as exc:
        parser.error(str(exc))
    print(
        f"{m['algo']} {m['env']} filter={m['safety_filter']} seed={m['seed']}: {m['timesteps']} steps "
        f"in {m['wall_clock_s']:.0f} s, success {m['final_success_rate']:.2f}, "
        f"distance {m['mean_final_distance']:.3f} m, train violations {m['violations_train']}, "
        f"eval violations {m['violations_eval']} -> {args.out}"
    )
    return 0

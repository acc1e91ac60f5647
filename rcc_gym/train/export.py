r"""``python -m rcc_gym.train.export``: a trained model as a policy that ships with the package.

Writes ``OUT/<ENV-ID>/policy.pth`` (the acting network alone: SAC and TQC
their actor, PPO its policy, saved by stable-baselines3's ``BasePolicy.save``)
and ``OUT/<ENV-ID>/card.json`` (:mod:`rcc_gym.agents.shipped`), checks that
the exported network acts exactly as the full model (the same actions, bit
for bit, on observations of a few episodes), then evaluates it as
``rcc-gym eval --env ID --filter TRAINED --agent pretrained --episodes N
--seed S`` does and records that evaluation in the card. Example::

    python -m rcc_gym.train.export runs/train/her-7R-wall-s0 --env RCC-7R-Wall-v0 \
        --command "python -m rcc_gym.train --algo her --env RCC-7R-Wall-v0 --seed 0 --out runs/train/her-7R-wall-s0"

``RUN`` is a run directory of ``python -m rcc_gym.train`` (its ``model.zip``,
``metrics.json`` and ``config.yml``) or a model ``.zip`` (the ``metrics.json``
and ``config.yml`` beside it are read when they are there). Without
``--command`` the training command is rebuilt from ``config.yml``; a bare
``.zip`` needs ``--command``. A model trained with observation normalization
(``normalize``) is refused: the shipped format carries the network alone, not
the running statistics it expects its observations scaled by.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import shlex
import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from rcc_gym.agents.shipped import (
    CARD_FILE,
    POLICIES_ENV,
    POLICY_FILE,
    POLICY_MODULES,
    PRETRAINED,
    file_sha256,
    policies_dir,
    pretrained,
    space_shapes,
)
from rcc_gym.errors import InvalidConfigError, MissingExtraError, RccGymError
from rcc_gym.extras import exit_missing, require

VERSION_MODULES = ("stable_baselines3", "sb3_contrib", "torch", "mujoco", "numpy", "gymnasium")
"""Whose versions a card records (with ``rcc_gym``) when the run's ``metrics.json`` gives none."""

TRAINING_FIELDS = (
    "seed",
    "timesteps",
    "wall_clock_s",
    "interrupted",
    "final_success_rate",
    "mean_final_distance",
    "violating_steps_train",
)
"""What a card copies of the run's ``metrics.json`` (its final evaluation: the card's episodes for a seed-0 run)."""

HELD_OUT_SEED = 1_000_000
"""The first episode seed of the evaluation: that of the training runs' final evaluation (``EVAL_SEED_OFFSET``)."""

CHECK_EPISODES = 3
"""Episodes whose observations the export compares the exported network's actions on with the full model's."""


def current_versions() -> dict[str, str]:
    """``rcc_gym``'s version and those of :data:`VERSION_MODULES` that are installed, and Python's."""
    from rcc_gym._version import __version__

    found = {"rcc_gym": __version__}
    for name in VERSION_MODULES:
        try:
            found[name] = str(importlib.import_module(name).__version__)
        except ImportError:
            continue
    found["python"] = platform.python_version()
    return found


def find_run(path: str | Path) -> tuple[Path, dict[str, Any] | None, dict[str, Any] | None]:
    """``(model.zip, metrics, config)`` of a run directory or of a ``.zip`` (``None``: no such file beside it)."""
    path = Path(path)
    model = path / "model.zip" if path.is_dir() else path
    if not model.is_file() or model.suffix != ".zip":
        raise InvalidConfigError(f"{path}: neither a run directory with a model.zip nor a model .zip")
    metrics = config = None
    if (model.parent / "metrics.json").is_file():
        metrics = json.loads((model.parent / "metrics.json").read_text())
    if (model.parent / "config.yml").is_file():
        import yaml

        config = yaml.safe_load((model.parent / "config.yml").read_text())
    return model, metrics, config


def command_of(config: dict[str, Any] | None) -> str | None:
    """The ``python -m rcc_gym.train`` command of a run's ``config.yml`` (its options that change the model)."""
    args = (config or {}).get("args")
    if not isinstance(args, dict):
        return None
    words = ["python", "-m", "rcc_gym.train"]
    for key in ("algo", "env", "safety_filter", "action_type", "timesteps", "seed", "n_envs", "hyperparams_file"):
        if args.get(key) is not None:
            words += [f"--{key.replace('_', '-')}", str(args[key])]
    if args.get("hyperparams"):
        words += ["--hyperparams", *map(str, args["hyperparams"])]
    if args.get("env_kwargs"):
        words += ["--env-kwargs", json.dumps(args["env_kwargs"])]
    if args.get("out") is not None:
        words += ["--out", str(args["out"])]
    return shlex.join(words)


def acting_network(model: Any) -> Any:
    """What acts: SAC's and TQC's ``actor``, else (PPO) the ``policy``; of stable-baselines3 or sb3-contrib."""
    network = getattr(model, "actor", None)
    if network is None:  # on-policy: the policy (its value head comes along, a few kB)
        network = model.policy
    module = type(network).__module__
    if module.split(".")[0] not in POLICY_MODULES:
        raise InvalidConfigError(f"the acting network is a {module}.{type(network).__qualname__}, not SB3's")
    return network


def algorithm_of(model: Any) -> str:
    """``sac``, ``tqc`` or ``ppo``: the algorithm whose policy ``model`` acts with.

    Read from the policy's module (``stable_baselines3.sac.policies``, ``sb3_contrib.tqc.policies``), not the
    model's class, which a ``.zip`` of another algorithm's policy could be loaded with.
    """
    parts = type(model.policy).__module__.split(".")
    return parts[1] if len(parts) > 2 and parts[1] != "common" else type(model).__name__.lower()


def _observations(env_id: str, model: Any, env_kwargs: dict[str, Any], episodes: int, seed: int) -> Iterator[Any]:
    """The observations at which ``model`` decides in ``episodes`` episodes of ``env_kwargs``' env.

    SB3's ``predict``, each action held ``action_repeat`` periods as in training.
    """
    import gymnasium as gym

    repeat = int(getattr(model, "action_repeat", 1))
    env = gym.make(env_id, **env_kwargs)
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            done, age, action = False, repeat, None
            while not done:
                if age >= repeat:
                    yield obs
                    action, age = model.predict(obs, deterministic=True)[0], 0
                obs, _, terminated, truncated, _ = env.step(action)
                age += 1
                done = terminated or truncated
    finally:
        env.close()


def check_actions(exported: Any, model: Any, observations: Iterator[Any]) -> int:
    """How many observations ``exported`` acts on as ``model`` does, bit for bit; raise at the first that differs."""
    count = 0
    for obs in observations:
        want = model.predict(obs, deterministic=True)[0]
        got = exported.predict(obs, deterministic=True)[0]
        if got.dtype != want.dtype or not np.array_equal(got, want):
            raise InvalidConfigError(f"the exported policy acts {got} where the model acts {want}")
        count += 1
    return count


@contextmanager
def policies_at(root: Path) -> Iterator[None]:
    """``$RCC_GYM_POLICIES`` set to ``root`` inside the block (the evaluation of ``"pretrained"`` reads it)."""
    before = os.environ.get(POLICIES_ENV)
    os.environ[POLICIES_ENV] = str(root)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(POLICIES_ENV, None)
        else:
            os.environ[POLICIES_ENV] = before


def export(
    run: str | Path,
    env_id: str,
    out: str | Path | None = None,
    episodes: int = 100,
    seed: int = HELD_OUT_SEED,
    command: str | None = None,
) -> dict[str, Any]:
    """Export the model of ``run`` as ``env_id``'s shipped policy under ``out``, evaluate it; the card.

    Args:
        run: a run directory of ``python -m rcc_gym.train`` or a model ``.zip``.
        env_id: the env it was trained on.
        out: the policies directory (default: the package's, ``rcc_gym/agents/policies``).
        episodes: episodes of the card's evaluation, >= 1.
        seed: episode ``i`` of the evaluation resets with seed ``seed + i``.
        command: the training command (default: rebuilt from the run's ``config.yml``).

    Raises:
        InvalidConfigError: one line: no model, another env's model, a model trained on normalized
            observations, no training command, or an exported network that does not act as the model.
    """
    import gymnasium as gym  # the ids are registered: this module's package, rcc_gym, is imported

    from rcc_gym.agents import PolicyAgent

    if isinstance(episodes, bool) or not (isinstance(episodes, int) and episodes >= 1):
        raise InvalidConfigError(f"--episodes must be an int >= 1, got {episodes!r}")
    if env_id not in gym.registry:
        raise InvalidConfigError(f"--env: {env_id!r} is not a registered env id")
    model_path, metrics, config = find_run(run)
    if metrics is not None and metrics.get("env") not in (None, env_id):
        raise InvalidConfigError(f"{model_path} was trained on {metrics['env']}, not {env_id}")
    command = command or command_of(config)
    if not command:
        raise InvalidConfigError(f"{model_path}: no config.yml beside it: give the training command with --command")

    plain = gym.make(env_id)
    try:
        model = PolicyAgent(plain, str(model_path)).model  # TQC, SAC or PPO, as `rcc-gym eval` loads it
    finally:
        plain.close()
    if getattr(model, "normalized_observations", False) or getattr(model, "observation_normalizer", None):
        raise InvalidConfigError(
            f"{model_path} was trained on normalized observations (normalize): a shipped policy carries its network "
            "alone, not the observation statistics; train it without normalize"
        )
    # What python -m rcc_gym.train saved with the model (else its metrics.json); a model without: rcc, its default.
    trained = dict(getattr(model, "training_env_kwargs", None) or (metrics or {}).get("env_kwargs") or {})
    safety_filter = str(trained.get("safety_filter", "rcc"))
    env_kwargs = {key: trained[key] for key in ("action_type", "observation_type") if key in trained}
    # Reward settings do not change what the policy meets; any other option does, and the card carries none.
    reward_only = {"safety_filter", "filter_kwargs", "reward_type", "distance_weight", "success_bonus", "joint_shaping"}
    other = sorted(set(trained) - set(env_kwargs) - reward_only)
    if other:
        raise InvalidConfigError(
            f"{model_path} was trained with env options {other}: a shipped policy is evaluated on the env id's "
            "defaults (action and observation type, filter options aside); train it without them"
        )
    if trained.get("filter_kwargs"):
        env_kwargs["filter_kwargs"] = dict(trained["filter_kwargs"])
    env_kwargs = json.loads(json.dumps(env_kwargs))  # as the card will give them back
    probe = gym.make(env_id, safety_filter=safety_filter, **env_kwargs)
    try:
        got = space_shapes(probe.observation_space), space_shapes(probe.action_space)
    finally:
        probe.close()
    want = space_shapes(model.observation_space), space_shapes(model.action_space)
    if got != want:
        raise InvalidConfigError(
            f"{model_path} acts on observations {want[0]} with actions {want[1]}; {env_id} with "
            f"{json.dumps(env_kwargs)} has {got[0]} and {got[1]}: not a model of {env_id}?"
        )

    root = policies_dir(out)
    root.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".export-", dir=root))  # moved into place once evaluated: no half export
    try:
        card = _write_and_evaluate(
            stage, env_id, model, model_path, metrics, command, safety_filter, env_kwargs, episodes, seed
        )
        folder = root / env_id
        folder.mkdir(exist_ok=True)
        for name in (POLICY_FILE, CARD_FILE):
            os.replace(stage / env_id / name, folder / name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return card


def _write_and_evaluate(
    root: Path,
    env_id: str,
    model: Any,
    model_path: Path,
    metrics: dict[str, Any] | None,
    command: str,
    safety_filter: str,
    env_kwargs: dict[str, Any],
    episodes: int,
    seed: int,
) -> dict[str, Any]:
    """Write ``root/env_id/policy.pth`` and ``card.json``, check the actions, evaluate; the card."""
    from rcc_gym.evaluation import evaluate

    folder = root / env_id
    folder.mkdir()
    network = acting_network(model)
    network.save(str(folder / POLICY_FILE))
    cls = type(network)
    kind = algorithm_of(model)
    algo = str((metrics or {}).get("algo") or kind)
    card: dict[str, Any] = {
        "env_id": env_id,
        "algo": algo if algo == kind else f"{algo}/{kind}",
        "policy_class": {"module": cls.__module__, "qualname": cls.__qualname__},
        "policy_file": POLICY_FILE,
        "policy_bytes": (folder / POLICY_FILE).stat().st_size,
        "policy_sha256": file_sha256(folder / POLICY_FILE),
        "safety_filter": safety_filter,
        "env_kwargs": env_kwargs,
        "action_repeat": int(getattr(model, "action_repeat", 1)),
        "training_command": command,
        "source": model_path.name,
        "versions": dict((metrics or {}).get("versions") or current_versions()),
        "training": {key: metrics[key] for key in TRAINING_FIELDS if key in metrics} if metrics else None,
    }
    (folder / CARD_FILE).write_text(json.dumps(card, indent=2) + "\n")

    checked = check_actions(
        pretrained(env_id, root),
        model,
        _observations(env_id, model, {"safety_filter": safety_filter, **env_kwargs}, CHECK_EPISODES, seed),
    )
    with policies_at(root):  # as `rcc-gym eval --agent pretrained` runs it
        row = evaluate(env_id, safety_filter, PRETRAINED, episodes, seed)
    eval_command = shlex.join(
        ["rcc-gym", "eval", "--env", env_id, "--filter", safety_filter, "--agent", PRETRAINED]
        + ["--episodes", str(episodes), "--seed", str(seed)]
    )
    card["evaluation"] = {
        "command": eval_command,
        "episodes": episodes,
        "seed": seed,
        "success_rate": row["success_rate"],
        "standard_error": row["standard_error"],
        "mean_final_distance": row["mean_final_distance"],
        "successes": [i for i, success in enumerate(row["successes"]) if success],
        "violations": row["violations"],
        "violating_steps": row["violating_steps"],
        "fallbacks": row["fallbacks"],
        "min_wall_distance": row["min_wall_distance"],
        "actions_checked": checked,
        "versions": current_versions(),
    }
    (folder / CARD_FILE).write_text(json.dumps(card, indent=2) + "\n")
    return card


def evaluation_line(card: dict[str, Any], folder: Path | None = None) -> str:
    """One line of a card's evaluation: success, distance, violations, the command; ``-> folder``."""
    e = card["evaluation"]
    where = f" -> {folder}" if folder is not None else ""
    return (
        f"{card['env_id']} {card['algo']} through {card['safety_filter']}: success {e['success_rate']:.2f} "
        f"({len(e['successes'])}/{e['episodes']}), mean final distance {e['mean_final_distance']:.3f} m, "
        f"violations {e['violations']} ({e['command']}){where}"
    )


def build_parser(prog: str = "python -m rcc_gym.train.export") -> argparse.ArgumentParser:
    """The command-line interface of ``python -m rcc_gym.train.export``."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    p.add_argument("run", metavar="RUN", help="a run directory of python -m rcc_gym.train, or a model .zip")
    p.add_argument("--env", required=True, help="the env id it was trained on (the directory of the export)")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="policies directory, OUT/ENV-ID/ gets policy.pth and card.json (default: rcc_gym/agents/policies)",
    )
    p.add_argument("--episodes", type=int, default=100, help="episodes of the card's evaluation (default %(default)s)")
    p.add_argument(
        "--seed",
        type=int,
        default=HELD_OUT_SEED,
        help="episode i is seeded SEED + i (default %(default)s: the held-out episodes of the training runs' final "
        "evaluation, seed 0)",
    )
    p.add_argument(
        "--command",
        default=None,
        help="the training command, for the card (default: rebuilt from the run's config.yml)",
    )
    return p


def main(argv: list[str] | None = None, prog: str = "python -m rcc_gym.train.export") -> int:
    """Entry point: export, evaluate, print the card's evaluation line. A bad input is one line, exit status 2."""
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    try:
        require("stable_baselines3", "train", prog, load=False)
        require("yaml", "train", prog, load=False)
    except MissingExtraError as exc:
        exit_missing(exc)
    try:
        card = export(args.run, args.env, args.out, args.episodes, args.seed, args.command)
    except RccGymError as exc:
        if isinstance(exc, ImportError):
            exit_missing(exc)
        parser.error(str(exc))
    print(evaluation_line(card, policies_dir(args.out) / args.env))
    return 0


if __name__ == "__main__":
    sys.exit(main())

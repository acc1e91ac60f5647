"""The ``rcc-gym`` command: demo, evaluation of violation counts, plots.

    rcc-gym demo [--env ID] [--agent paper|pretrained] [--seed S] [--out DIR] [--video] [--env-kwargs JSON]
    rcc-gym eval --env ID[,ID...] --filter NAME[,...] --agent NAME[,...] --episodes N --seed S
                 --out FILE.json [--video DIR] [--env-kwargs JSON]
    rcc-gym teleop [--env ID] [--filter NAME] [--record FILE.npz] [--script] [--env-kwargs JSON]
    rcc-gym plot FILE.npz [--out FILE.png]
    rcc-gym figures [--out DIR]
    rcc-gym core-3r
    rcc-gym train --algo ALGO --env ID --out DIR [...]   (python -m rcc_gym.train)

``rcc-gym COMMAND --help`` describes every option, its default and its choices.
Every output goes where ``--out`` says, by default under ``runs/``
(``make results`` regenerates the published ones under ``docs/``). A bad
option or env id is one line and exit status 2, before any work; so is a
missing optional dependency, which names the extra to install
(:mod:`rcc_gym.extras`).

``--env-kwargs JSON`` passes ``gym.make`` keyword arguments to the envs: your
own arm for ``RCC-Arm-v0`` (``eval``; ``python -m rcc_gym.train`` takes it
too), the servo-driven mode (``{"dynamics": "servo", "servo_bandwidth": 20}``,
every command). ``teleop`` and ``demo`` drive the three named arms only: their
scripted person and the paper's operator start from each arm's paper
configuration. The printed tables give distances to the wall in millimetres
and distances to the target in metres, as docs/ does; ``eval``'s CSV and JSON
keep the result's keys and metres.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rcc_gym.envs.reach import ACTION_TYPES, COST_KINDS
from rcc_gym.envs.registration import parse_env_kwargs
from rcc_gym.errors import InvalidConfigError, MissingExtraError, RccGymError
from rcc_gym.extras import exit_missing, require

DEMO_JOINTS = {3: (0, 1, 2), 7: (0, 3, 6)}

DETERMINISTIC_AGENTS = ("paper",)
"""Agents whose episodes do not depend on the seed (the paper's scenario: its start and target path): their
``eval`` rows hold ``--episodes`` identical episodes, which ``eval`` says."""

FILTER_MODULES = {"qp": ("qpsolvers",), "mink": ("qpsolvers", "mink"), "ruckig": ("ruckig",)}
"""The modules (of the ``baselines`` extra) that a filter needs beyond the core."""


def _require_filters(filters: Sequence[str], what: str) -> None:
    """:class:`MissingExtraError` if a filter of ``filters`` needs a module that is not installed."""
    for name in filters:
        for module in FILTER_MODULES.get(name, ()):
            require(module, "baselines", f"{what} --filter {name}", load=False)


def _require_video(what: str) -> None:
    """Gymnasium's ``RecordVideo`` writes through moviepy (the ``viz`` extra)."""
    require("moviepy", "viz", f"{what} --video", load=False)


KEY_COLUMNS = ("env", "filter", "agent", "run", "arm")
"""Columns that name a row: left-aligned, and repeated in each part of a table too wide for the console."""

SERVO_EXAMPLE = '{"dynamics": "servo", "servo_bandwidth": 20}'

ENV_KWARGS_HELP = (
    f"a JSON object of gym.make keyword arguments, e.g. '{SERVO_EXAMPLE}' or, for RCC-Arm-v0 (your own arm), "
    "its model_path, velocity_limits and acceleration_limits; a filter_kwargs entry goes over the filter's "
    "defaults (default: none)"
)
"""The help of ``rcc-gym eval --env-kwargs`` (``python -m rcc_gym.train`` has its own)."""

TELEOP_ENV_KWARGS_HELP = (
    f"a JSON object of gym.make keyword arguments of both arms, e.g. '{SERVO_EXAMPLE}'; a filter_kwargs entry "
    "goes over the driven arm's filter defaults. RCC-Arm-v0 is not offered: the scripted person's waypoints "
    "and the start are the named arms' (default: none)"
)
"""The help of ``rcc-gym teleop --env-kwargs``."""


def _check_envs(make: Any, envs: Sequence[tuple[str, str, dict[str, Any]]], given: bool) -> None:
    """Build and close ``make(env_id, filter, kwargs)`` for each of ``envs``: a bad argument is one line, up front.

    ``given``: whether the kwargs came from ``--env-kwargs`` (its errors then name it).
    """
    from rcc_gym.env_ids import ROBOT_OF_ID

    seen = set()
    for env_id, filt, kwargs in envs:
        key = (env_id, filt, json.dumps(kwargs, sort_keys=True, default=str))
        if key in seen:
            continue
        seen.add(key)
        try:
            make(env_id, filt, kwargs).close()
        except (TypeError, ValueError, OSError, RccGymError) as exc:
            if isinstance(exc, ImportError):  # a missing extra: its own message
                raise
            text = f"{env_id} with --filter {filt}: {' '.join(str(exc).split())}"
            if given:
                text = f"--env-kwargs: {text}"
            elif ROBOT_OF_ID.get(env_id, "") is None:
                text += " (RCC-Arm-v0 is your own arm: give it with --env-kwargs)"
            raise InvalidConfigError(text) from exc


def _widths(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[int]:
    return [max([len(h), *(len(r[j]) for r in rows)]) for j, h in enumerate(header)]


def _column_groups(header: Sequence[str], widths: Sequence[int], width: int, gap: int, edge: int) -> list[list[int]]:
    """Column indices of each part of a table at most ``width`` wide: the :data:`KEY_COLUMNS`, then the others.

    A column of ``w`` characters takes ``w + gap``, the table ``edge`` more. A part has at least one other column
    (wider than ``width`` then, where one column alone is).
    """
    keys = [j for j, h in enumerate(header) if h in KEY_COLUMNS]
    rest = [j for j in range(len(header)) if j not in keys]
    if not rest:
        return [keys]
    groups: list[list[int]] = []
    used = edge + sum(widths[j] + gap for j in keys)
    current: list[int] = []
    for j in rest:
        if current and used + widths[j] + gap > width:
            groups.append(keys + current)
            used, current = edge + sum(widths[k] + gap for k in keys), []
        current.append(j)
        used += widths[j] + gap
    groups.append(keys + current)
    return [sorted(g) for g in groups]


def _table(title: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Print ``rows`` under ``header`` with rich (plain aligned text without it), every name and value in full.

    Titles, headers and cells are text, never rich markup (a header's ``[mm]`` stays). A table wider than the
    console (80 columns through a pipe) is printed in parts, each with the :data:`KEY_COLUMNS` and as many of
    the other columns as fit.
    """
    cells = [[str(c) for c in row] for row in rows]
    widths = _widths(header, cells)
    try:
        from rich.console import Console
        from rich.markup import escape
        from rich.table import Table
    except ImportError:  # rich comes with the [train] extra; plain text otherwise
        import shutil

        print(title)
        for group in _column_groups(header, widths, shutil.get_terminal_size().columns, 2, -2):
            for line in ([header[j] for j in group], *([r[j] for j in group] for r in cells)):
                print("  ".join(c.ljust(widths[j]) if header[j] in KEY_COLUMNS else c.rjust(widths[j])
                                for c, j in zip(line, group, strict=True)).rstrip())  # fmt: skip
            print()
        return
    console = Console()
    for i, group in enumerate(_column_groups(header, widths, console.width, 3, 1)):
        table = Table(title=escape(title) if i == 0 else None)
        for j in group:
            justify = "left" if header[j] in KEY_COLUMNS else "right"
            table.add_column(escape(header[j]), justify=justify, overflow="fold")
        for row in cells:
            table.add_row(*(escape(row[j]) for j in group))
        console.print(table)


DEMO = ("rcc", "none")
"""The filters of ``rcc-gym demo``'s two runs."""

DEMO_AGENTS = ("paper", "pretrained")
"""``rcc-gym demo --agent``: the paper's operator on its scenario, or the policy shipped for the env."""

WALL_COLUMN = "min wall distance [mm]"
"""The printed tables' column of the smallest link/wall distance: millimetres in every command, as in docs/."""


def _mm(distance: float | None) -> str:
    """A distance [m] in millimetres for the tables, ``-`` for none (no wall, or NaN)."""
    return "-" if distance is None or np.isnan(distance) else f"{distance * 1e3:.1f}"


def _demo(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import rcc_gym  # noqa: F401 - registers the ids
    from rcc_gym.agents import make_agent
    from rcc_gym.envs.registration import PAPER_FILTER_OPTIONS
    from rcc_gym.evaluation import run_episode
    from rcc_gym.paper.figures import plot_episode
    from rcc_gym.paper.operators import PaperOperator

    require("matplotlib", "viz", "rcc-gym demo", load=False)  # the figure, drawn after both runs
    if args.video:
        _require_video("rcc-gym demo")
    reserved = {"safety_filter": "the demo (rcc, then none)", "max_episode_steps": "--steps", "render_mode": "--video"}
    kwargs = parse_env_kwargs(args.env_kwargs, reserved=reserved)
    pretrained = args.agent == "pretrained"
    who = "the paper's operator"
    envs = {name: kwargs for name in DEMO}
    if pretrained:  # the policy's training options (action and observation type, its filter's options)
        from rcc_gym.agents.shipped import read_card
        from rcc_gym.evaluation import with_training_options

        card = read_card(args.env)  # no policy for the env: one line naming those that have one
        require("stable_baselines3", "train", "rcc-gym demo --agent pretrained", load=False)
        envs = {name: with_training_options("pretrained", name, kwargs, args.env) for name in DEMO}
        algo, trained = card.get("algo", "trained"), card["safety_filter"]
        who = f"the shipped {algo} policy (trained through {trained}), episode seed {args.seed}"
    if kwargs:
        _check_envs(lambda e, f, kw: gym.make(e, safety_filter=f, **kw), [(args.env, f, envs[f]) for f in DEMO], True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    records, rows, videos = {}, [], []
    for name in DEMO:
        render_mode = "rgb_array" if args.video else None
        env = gym.make(
            args.env, safety_filter=name, max_episode_steps=args.steps, render_mode=render_mode, **envs[name]
        )
        if args.video:
            env = _record_video(env, out / "videos", f"demo_{name}")
            videos.append(out / "videos" / f"demo_{name}-episode-0.mp4")
        try:
            if pretrained:  # one reset episode of the env (seed), the policy through the filter, then without
                rec = run_episode(env, make_agent("pretrained", env), seed=args.seed)
            else:
                rec = run_episode(env, PaperOperator(env))
        finally:
            env.close()
        rec.save(out / f"demo_{name}.npz")
        records[f"safety_filter={name!r}"] = rec
        counts = rec.costs.sum(axis=0).astype(int)
        min_d = float(np.nanmin(rec.distance)) if np.isfinite(rec.distance).any() else None
        err = float(np.linalg.norm(rec.ee[-1] - rec.target[-1]))
        rows.append([name, len(rec.v), *counts, _mm(min_d), f"{err:.3f}"])
    _table(
        f"{args.env}, {who}: steps breaking each limit, with the default filter and without",
        ["filter", "steps", *COST_KINDS, WALL_COLUMN, "final distance [m]"],
        rows,
    )
    n = records["safety_filter='rcc'"].q.shape[1]
    robot = {"RCC-7R-Wall-v0": "7r_wall"}.get(args.env, "")
    envelope = PAPER_FILTER_OPTIONS.get(robot, {}).get("envelope")
    figure = plot_episode(records, out / "demo.png", DEMO_JOINTS.get(n), envelope, title=args.env)
    print(f"figure: {figure}" + "".join(f"\nvideo: {v}" for v in videos))
    return 0


def _record_video(env: Any, folder: Path, prefix: str) -> Any:
    """``env`` (rendering ``rgb_array``) in Gymnasium's ``RecordVideo``: episode K to ``folder/prefix-episode-K.mp4``.

    It writes at the env's ``metadata["render_fps"]`` (100: real time) through moviepy (the ``viz`` extra).
    """
    from gymnasium.wrappers import RecordVideo

    with warnings.catch_warnings():  # several runs share the folder, each under its own prefix
        warnings.filterwarnings("ignore", message=".*Overwriting existing videos")
        return RecordVideo(env, str(folder), episode_trigger=lambda episode: True, name_prefix=prefix)


def _split(value: str) -> list[str]:
    return [v for v in value.split(",") if v]


def _check_eval(args: argparse.Namespace, combos: list[tuple[str, str, str]]) -> None:
    """Everything ``eval`` can check before its grid runs: ids, names, sizes and optional dependencies."""
    from rcc_gym.distributed import check_grid
    from rcc_gym.train.rllib_policy import is_rllib_checkpoint

    if not combos:
        raise InvalidConfigError("--env, --filter and --agent need at least one name each")
    for name, value in (("--episodes", args.episodes), ("--chunk", args.chunk)):
        if value < 1:
            raise InvalidConfigError(f"{name} must be >= 1, got {value}")
    check_grid(combos)  # env ids, filter names, agents: one line naming the first unknown one
    _require_filters(_split(args.filter), "rcc-gym eval")
    for agent in _split(args.agent):
        if agent.endswith(".zip") or agent == "pretrained":
            require("stable_baselines3", "train", f"rcc-gym eval --agent {agent}", load=False)
        elif is_rllib_checkpoint(agent):
            require("ray", "ray", f"rcc-gym eval --agent {agent}", load=False)
    if args.ray is not None:
        require("ray", "ray", "rcc-gym eval --ray", load=False)
    if args.video:
        _require_video("rcc-gym eval")
    _check_eval_envs(args, combos)


def _eval_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The ``gym.make`` keyword arguments of every row: ``--action-type`` and ``--env-kwargs``."""
    kwargs = parse_env_kwargs(args.env_kwargs, reserved={"safety_filter": "--filter", "action_type": "--action-type"})
    return ({"action_type": args.action_type} if args.action_type else {}) | kwargs


def _check_eval_envs(args: argparse.Namespace, combos: list[tuple[str, str, str]]) -> None:
    """Build each row's env once, as :func:`~rcc_gym.evaluation.evaluate` will, before the grid runs.

    Only where ``--env-kwargs`` is given or an env is the custom arm: a bad argument is then one line.
    """
    import gymnasium as gym

    from rcc_gym.env_ids import ROBOT_OF_ID
    from rcc_gym.evaluation import with_training_options

    kwargs = _eval_kwargs(args)
    if args.env_kwargs is None and all(ROBOT_OF_ID.get(e, "") is not None for e, _, _ in combos):
        return
    envs = [(e, f, with_training_options(a, f, kwargs, e)) for e, f, a in combos]
    _check_envs(lambda e, f, kw: gym.make(e, safety_filter=f, **kw), envs, args.env_kwargs is not None)


def _eval(args: argparse.Namespace) -> int:
    import rcc_gym  # noqa: F401
    from rcc_gym.evaluation import evaluate

    combos = [(e, f, a) for e in _split(args.env) for f in _split(args.filter) for a in _split(args.agent)]
    _check_eval(args, combos)
    if args.video:  # checked before the grid runs, not after
        try:
            Path(args.video).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InvalidConfigError(f"--video: cannot make the directory {args.video!r}: {exc}") from exc
    if args.episodes > 1 and any(a in DETERMINISTIC_AGENTS for a in _split(args.agent)):
        print(f"--agent paper replays the paper's scenario, the same for every seed: its {args.episodes} episodes "
              "are identical")  # fmt: skip
    results = []
    try:
        from rich.progress import track
    except ImportError:

        def track(seq: Sequence, description: str = "") -> Sequence:  # type: ignore[misc]
            return seq

    kwargs = _eval_kwargs(args)
    failures: list[dict[str, Any]] = []
    if args.ray is not None:  # --ray [ADDRESS]: the same rows from Ray tasks (rcc_gym.distributed)
        from rcc_gym.distributed import evaluate_on_ray

        results, failed = evaluate_on_ray(
            combos, args.episodes, args.seed, address=args.ray or None, chunk=args.chunk, **kwargs
        )
        failures = [f.as_row() for f in failed]
    else:
        for env_id, filt, agent in track(combos, description="evaluating"):
            results.append(evaluate(env_id, filt, agent, args.episodes, args.seed, **kwargs))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results + failures, indent=2))
    header = [
        "env",
        "filter",
        "agent",
        "episodes",
        "steps",
        *COST_KINDS,
        "min_wall_distance",
        "success_rate",
        "mean_final_distance",
        "mean_tracking_error",
        "fallbacks",
        "filter_time_us",
    ]
    rows = [
        [
            r["env"],
            r["filter"],
            r["agent"],
            r["episodes"],
            r["steps"],
            *(r["violations"][k] for k in COST_KINDS),
            "" if r["min_wall_distance"] is None else f"{r['min_wall_distance']:.4f}",
            f"{r['success_rate']:.2f}",
            f"{r['mean_final_distance']:.3f}",
            f"{r['mean_tracking_error']:.3f}",
            r["fallbacks"],
            f"{r['filter_time_us']:.0f}",
        ]
        for r in results
    ]
    with out.with_suffix(".csv").open("w", newline="") as fh:  # the JSON's keys and units [m], [µs]
        failed_rows = [[f["env"], f["filter"], f["agent"], f["episodes"], "FAILED: " + f["error"]] for f in failures]
        csv.writer(fh).writerows([header, *rows, *failed_rows])
    printed = [*header[:9], WALL_COLUMN, "success rate", "final distance [m]", "tracking error [m]", "fallbacks"]
    printed.append("filter time [µs]")
    for row, r in zip(rows, results, strict=True):
        row[9] = _mm(r["min_wall_distance"])
    _table(f"violating steps ({args.episodes} episodes each, seed {args.seed})", printed, rows)
    print(f"wrote {out} and {out.with_suffix('.csv')}")
    if args.video:  # after the results are written: a failing video loses no row
        for env_id, filt, agent in combos:
            print(f"video: {_eval_video(Path(args.video), env_id, filt, agent, args.seed, kwargs)}")
    for f in failures:
        print(f"FAILED {f['env']} / {f['filter']} / {f['agent']}: {f['error']}", file=sys.stderr)
    return 1 if failures else 0


def _eval_video(folder: Path, env_id: str, filt: str, agent: str, seed: int, kwargs: dict[str, Any]) -> Path:
    """The first episode of an ``eval`` row again, recorded by ``RecordVideo``; the video's path."""
    import gymnasium as gym

    from rcc_gym.agents import make_agent
    from rcc_gym.evaluation import run_episode, with_training_options

    kwargs = with_training_options(agent, filt, kwargs, env_id)  # as evaluate() builds a policy's env
    prefix = "_".join([env_id, filt, Path(agent).stem])
    env = _record_video(gym.make(env_id, safety_filter=filt, render_mode="rgb_array", **kwargs), folder, prefix)
    try:
        run_episode(env, make_agent(agent, env, seed=seed), seed=seed)
    finally:
        env.close()
    return folder / f"{prefix}-episode-0.mp4"


def _plot(args: argparse.Namespace) -> int:
    from rcc_gym.evaluation import EpisodeRecord
    from rcc_gym.paper.figures import plot_episode
    from rcc_gym.teleop.record import load_shadow

    require("matplotlib", "viz", "rcc-gym plot", load=False)
    rec = EpisodeRecord.load(args.file)
    out = args.out or str(Path(args.file).with_suffix(".png"))
    shadow = load_shadow(args.file)  # a teleoperated run: the driven arm and its raw shadow side by side
    records = {Path(args.file).stem: rec} if shadow is None else {"driven arm": rec, "raw shadow arm": shadow}
    print(plot_episode(records, out, DEMO_JOINTS.get(rec.q.shape[1])))
    return 0


def _teleop(args: argparse.Namespace) -> int:
    _require_filters([args.filter], "rcc-gym teleop")
    loop_kwargs = _teleop_kwargs(args)
    if args.script:
        return _teleop_script(args, loop_kwargs)
    require("loop_rate_limiters", "viz", "rcc-gym teleop (real-time pacing; --script needs none)", load=False)
    from rcc_gym.teleop.viewer import teleop

    if args.env_kwargs is not None:  # checked before the window opens
        _teleop_loop(args, loop_kwargs).close()
    state = teleop(
        args.env, args.filter, record=args.record, step=args.step, ghost=not args.no_ghost, gain=args.gain,
        **loop_kwargs,
    )  # fmt: skip
    _teleop_table(args, state)
    return 0


def _teleop_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``TeleopLoop``'s ``env_kwargs`` (both arms) and ``filter_kwargs`` (the driven arm's) of ``--env-kwargs``."""
    kwargs = parse_env_kwargs(args.env_kwargs, reserved={"safety_filter": "--filter"})
    filter_kwargs = kwargs.pop("filter_kwargs", None)
    return {"env_kwargs": kwargs} | ({"filter_kwargs": filter_kwargs} if filter_kwargs else {})


def _teleop_loop(args: argparse.Namespace, loop_kwargs: dict[str, Any], record: bool = False) -> Any:
    """The ``TeleopLoop`` of ``args``; an argument of ``--env-kwargs`` that its envs refuse is one line."""
    from rcc_gym.teleop import TeleopLoop

    try:
        return TeleopLoop(args.env, args.filter, gain=args.gain, record=record, **loop_kwargs)
    except (TypeError, ValueError, OSError, RccGymError) as exc:
        if args.env_kwargs is None or isinstance(exc, ImportError):
            raise
        raise InvalidConfigError(f"--env-kwargs: {args.env}: {' '.join(str(exc).split())}") from exc


def _teleop_script(args: argparse.Namespace, loop_kwargs: dict[str, Any]) -> int:
    from rcc_gym.teleop import ScriptedSource
    from rcc_gym.teleop.scripts import person

    loop = _teleop_loop(args, loop_kwargs, record=args.record is not None)
    try:
        source = ScriptedSource(person(args.env, loop.target, loop.dt))
        start = time.perf_counter()
        state = loop.run(source)
        seconds, ticks = time.perf_counter() - start, loop.ticks
        print(f"{ticks} control periods in {seconds:.2f} s: {ticks * loop.dt / seconds:.0f}x real time, both arms")
        if args.record is not None:
            print(f"recorded {loop.ticks} ticks: {loop.save(args.record)}")
    finally:
        loop.close()
    _teleop_table(args, state)
    return 0


def _teleop_table(args: argparse.Namespace, state: Any) -> None:
    rows = [
        [arm, *(counts[k] for k in COST_KINDS), _mm(d)]
        for arm, counts, d in (
            (f"driven ({args.filter})", state.counts, state.closest),
            ("raw shadow", state.shadow_counts, state.shadow_closest),
        )
    ]
    title = f"{args.env}, {state.tick} control periods: periods breaking each limit"
    _table(title, ["arm", *COST_KINDS, WALL_COLUMN], rows)


def _figures(args: argparse.Namespace) -> int:
    from rcc_gym.paper.fig11 import make_fig11
    from rcc_gym.paper.figures import make_fig8, make_fig10

    require("matplotlib", "viz", "rcc-gym figures", load=False)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig8 = make_fig8(out)
    fig10 = make_fig10(out)
    fig11 = make_fig11(out / "fig11_braking.png")
    print(json.dumps({"fig8": fig8, "fig10": fig10, "fig11": fig11}, indent=2, default=str))
    return 0


def _core_3r(args: argparse.Namespace) -> int:
    from rcc_gym.paper.scenarios import run_paper_3r

    log = run_paper_3r()
    from rcc_gym.envs.reach import VIOLATION_TOLERANCE as tol
    from rcc_gym.envs.reach import outside

    lim = log.limits
    pos = int(outside(log.q, lim.q_min, lim.q_max, tol["position"]).sum())
    vel = int(outside(log.v, lim.v_min, lim.v_max, tol["velocity"]).sum())
    acc = int(outside(log.a, lim.a_min, lim.a_max, tol["acceleration"]).sum())
    print(f"paper IV-A at the core level, 3R planar arm, {len(log.t)} iterations at dt = {log.dt} s")
    print(f"  violations: position {pos}, velocity {vel}, acceleration {acc}")
    print(f"  peak |a| per joint [rad/s^2]: {np.abs(log.a).max(axis=0).round(3)}")
    print(f"  final tracking error [m]: {np.linalg.norm(log.x[-1] - log.target[-1]):.4f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``rcc-gym`` parser; choices come from the package's registries (env ids, filters, operators)."""
    import inspect

    from rcc_gym.agents import ProportionalOperator, operators
    from rcc_gym.env_ids import ENV_IDS
    from rcc_gym.envs.registration import FILTER_NAMES
    from rcc_gym.teleop.events import KeySource
    from rcc_gym.teleop.loop import TELEOP_ENV_IDS

    agents = ", ".join(operators())
    parser = argparse.ArgumentParser(prog="rcc-gym", description="Constraint-compliant control for gymnasium arms.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = sub.add_parser("demo", help="the paper's scenario (or a shipped policy) with and without the filter")
    demo.add_argument("--env", default="RCC-7R-Wall-v0", choices=TELEOP_ENV_IDS, help="env id (default %(default)s)")
    demo.add_argument(
        "--agent",
        default="paper",
        choices=DEMO_AGENTS,
        help="the paper's operator on the paper's scenario, or the trained policy that ships with the package for "
        "the env (pretrained) on the episode of --seed, run with its training options (default %(default)s)",
    )
    demo.add_argument(
        "--seed",
        type=int,
        default=0,
        help="with --agent pretrained, the seed of the episode's reset (its start and target); the paper's "
        "scenario is the same for every seed (default %(default)s)",
    )
    demo.add_argument("--out", default="runs/demo", help="output directory (default %(default)s)")
    demo.add_argument("--steps", type=int, default=300, help="control periods of each run (default %(default)s)")
    demo.add_argument(
        "--video",
        action="store_true",
        help="also record both runs with gymnasium's RecordVideo, to OUT/videos/demo_FILTER-episode-0.mp4",
    )
    demo.add_argument(
        "--env-kwargs",
        default=None,
        metavar="JSON",
        help=f"a JSON object of gym.make keyword arguments of both runs, e.g. '{SERVO_EXAMPLE}'; a filter_kwargs "
        "entry goes over the rcc run's filter defaults (default: none)",
    )
    demo.set_defaults(func=_demo)

    ev = sub.add_parser("eval", help="violation counts of filters under operators")
    ev.add_argument(
        "--env",
        required=True,
        help=f"env ids, comma-separated, of {', '.join(ENV_IDS)} (RCC-Arm-v0, your own arm, needs --env-kwargs)",
    )
    ev.add_argument("--filter", required=True, help=f"filter names, comma-separated, of {', '.join(FILTER_NAMES)}")
    ev.add_argument(
        "--agent",
        required=True,
        help=f"agents, comma-separated: {agents}, pretrained (the trained policy that ships with the package for "
        "the env id, run with its training options), a stable-baselines3 .zip path or an RLlib checkpoint directory",
    )
    ev.add_argument(
        "--episodes",
        type=int,
        default=10,
        help="seeded episodes per row; the paper operator is deterministic by design (the paper's start and target "
        "path, whatever the seed): its episodes are identical (default %(default)s)",
    )
    ev.add_argument(
        "--seed",
        type=int,
        default=0,
        help="episode i is seeded SEED + i (its start and target), its operator too (default %(default)s)",
    )
    ev.add_argument(
        "--action-type",
        default=None,
        choices=list(ACTION_TYPES),
        help="the envs' action type (default: the env's, or the policy's training one)",
    )
    ev.add_argument("--out", default="runs/eval.json", help="JSON results, a CSV beside it (default %(default)s)")
    ev.add_argument(
        "--video",
        default=None,
        metavar="DIR",
        help="also record each row's first episode with gymnasium's RecordVideo into DIR (default: none)",
    )
    ev.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run the rows as Ray tasks: a new local instance, or join ADDRESS (auto, ray://host:port); "
        "needs the rcc_gym[ray] extra (default: sequential, in this process)",
    )
    ev.add_argument("--chunk", type=int, default=10, help="episodes per Ray task, with --ray (default %(default)s)")
    ev.add_argument("--env-kwargs", default=None, metavar="JSON", help=ENV_KWARGS_HELP)
    ev.set_defaults(func=_eval)

    gain = inspect.signature(ProportionalOperator).parameters["gain"].default
    step = inspect.signature(KeySource).parameters["step"].default
    tele = sub.add_parser("teleop", help="drive an arm yourself in MuJoCo's viewer, through the filter")
    tele.add_argument("--env", default="RCC-7R-Wall-v0", choices=TELEOP_ENV_IDS, help="env id (default %(default)s)")
    tele.add_argument(
        "--filter", default="rcc", choices=FILTER_NAMES, help="filter of the driven arm (default %(default)s)"
    )
    tele.add_argument(
        "--record", default=None, metavar="FILE", help="save the run as .npz for rcc-gym plot (default: not saved)"
    )
    tele.add_argument("--step", type=float, default=step, help="target move per key press [m] (default %(default)s)")
    tele.add_argument(
        "--gain", type=float, default=gain, help="the proportional operator's gain [1/s] (default %(default)s)"
    )
    tele.add_argument("--no-ghost", action="store_true", help="do not draw the raw shadow arm")
    tele.add_argument(
        "--script",
        action="store_true",
        help="no window: a scripted person drags the target through the wall and past the joint ranges",
    )
    tele.add_argument("--env-kwargs", default=None, metavar="JSON", help=TELEOP_ENV_KWARGS_HELP)
    tele.set_defaults(func=_teleop)

    plot = sub.add_parser("plot", help="plot a recorded run (.npz from demo or teleop)")
    plot.add_argument("file", help="the .npz of rcc-gym demo (runs/demo/demo_rcc.npz) or of teleop --record")
    plot.add_argument("--out", default=None, help="PNG to write (default: FILE with .png)")
    plot.set_defaults(func=_plot)

    figs = sub.add_parser("figures", help="regenerate the paper's Fig. 8, 10 and 11")
    figs.add_argument(
        "--out",
        default="runs/figures",
        help="output directory (default %(default)s; the published ones: make results, or --out docs/figures)",
    )
    figs.set_defaults(func=_figures)

    core = sub.add_parser("core-3r", help="the paper's 3R simulation at the level of the control law")
    core.set_defaults(func=_core_3r)

    train = sub.add_parser(
        "train",
        add_help=False,  # --help is python -m rcc_gym.train's
        help="train PPO or SAC through the filter: python -m rcc_gym.train (rcc-gym train --help)",
    )
    train.add_argument(
        "train_args",
        nargs=argparse.REMAINDER,
        metavar="...",
        help="the options of python -m rcc_gym.train (--algo, --env, --out...), passed on as they are",
    )
    train.set_defaults(func=lambda args: _train(args.train_args))
    return parser


def _train(argv: Sequence[str]) -> int:
    """``rcc-gym train ARGS``: ``python -m rcc_gym.train ARGS`` in this process."""
    require("yaml", "train", "rcc-gym train")  # rcc_gym.train.cli reads its hyperparameters with it
    from rcc_gym.train.cli import main as train_main

    return train_main(list(argv), prog="rcc-gym train")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rcc-gym`` console script.

    A bad env id, agent or option (:class:`~rcc_gym.errors.RccGymError`) is one line on stderr naming it,
    exit status 2, before any work; so is a missing optional dependency, naming the extra to install.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["train"]:  # everything after it is python -m rcc_gym.train's, --help included
        try:
            return _train(argv[1:])
        except MissingExtraError as exc:
            exit_missing(exc)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except RccGymError as exc:
        if isinstance(exc, ImportError):  # MissingExtraError, or Ray's own error: the extra to install
            exit_missing(exc)
        print(f"rcc-gym {args.command}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    sys.exit(main())

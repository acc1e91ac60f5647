"""The ``rcc-gym`` command: demo, evaluation of violation counts, plots.

rcc-gym demo [--env ID] [--out DIR] [--video]
rcc-gym eval --env ID[,ID...] --filter NAME[,...] --agent NAME[,...] --episodes N --seed S --out FILE.json
rcc-gym plot FILE.npz [--out FILE.png]
rcc-gym core-3r
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rcc_gym.envs.reach import ACTION_TYPES, COST_KINDS
from rcc_gym.errors import RccGymError

DEMO_JOINTS = {3: (0, 1, 2), 7: (0, 3, 6)}


def _table(title: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # rich comes with the [train] extra; plain text otherwise
        print(title)
        print(" | ".join(header))
        for row in rows:
            print(" | ".join(str(c) for c in row))
        return
    table = Table(title=title)
    for h in header:
        table.add_column(h, justify="right" if h not in ("env", "filter", "agent", "run") else "left")
    for row in rows:
        table.add_row(*(str(c) for c in row))
    Console().print(table)


def _demo(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import rcc_gym  # noqa: F401 - registers the ids
    from rcc_gym.envs.registration import PAPER_FILTER_OPTIONS
    from rcc_gym.evaluation import run_episode
    from rcc_gym.paper.figures import plot_episode
    from rcc_gym.paper.operators import PaperOperator

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    records, rows = {}, []
    for name in ("rcc", "none"):
        env = gym.make(
            args.env, safety_filter=name, max_episode_steps=args.steps, render_mode="rgb_array" if args.video else None
        )
        frames: list | None = [] if args.video and name == "rcc" else None
        rec = run_episode(env, PaperOperator(env), frames=frames)
        env.close()
        rec.save(out / f"demo_{name}.npz")
        records[f"safety_filter={name!r}"] = rec
        counts = rec.costs.sum(axis=0).astype(int)
        min_d = float(np.nanmin(rec.distance)) if np.isfinite(rec.distance).any() else None
        err = float(np.linalg.norm(rec.ee[-1] - rec.target[-1]))
        rows.append([name, len(rec.v), *counts, "-" if min_d is None else f"{min_d * 100:.2f} cm", f"{err:.3f}"])
        if frames:
            _write_video(frames, out / "demo.mp4", fps=int(round(1 / rec.dt)))
    _table(
        f"{args.env}, the paper's operator: steps breaking each limit, with the default filter and without",
        ["filter", "steps", "position", "velocity", "accel.", "collision", "min wall dist", "final error [m]"],
        rows,
    )
    n = records["safety_filter='rcc'"].q.shape[1]
    robot = {"RCC-7R-Wall-v0": "7r_wall"}.get(args.env, "")
    envelope = PAPER_FILTER_OPTIONS.get(robot, {}).get("envelope")
    figure = plot_episode(records, out / "demo.png", DEMO_JOINTS.get(n), envelope, title=args.env)
    print(f"figure: {figure}" + (f"\nvideo: {out / 'demo.mp4'}" if args.video else ""))
    return 0


def _write_video(frames: list, path: Path, fps: int) -> None:
    import imageio.v2 as imageio

    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as writer:
        for frame in frames[::2]:
            writer.append_data(frame)


def _split(value: str) -> list[str]:
    return [v for v in value.split(",") if v]


def _eval(args: argparse.Namespace) -> int:
    import rcc_gym  # noqa: F401
    from rcc_gym.evaluation import evaluate

    combos = [(e, f, a) for e in _split(args.env) for f in _split(args.filter) for a in _split(args.agent)]
    results = []
    try:
        from rich.progress import track
    except ImportError:

        def track(seq: Sequence, description: str = "") -> Sequence:  # type: ignore[misc]
            return seq

    kwargs = {"action_type": args.action_type} if args.action_type else {}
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
    with out.with_suffix(".csv").open("w", newline="") as fh:
        failed_rows = [[f["env"], f["filter"], f["agent"], f["episodes"], "FAILED: " + f["error"]] for f in failures]
        csv.writer(fh).writerows([header, *rows, *failed_rows])
    _table(f"violating steps ({args.episodes} episodes each, seed {args.seed})", header, rows)
    print(f"wrote {out} and {out.with_suffix('.csv')}")
    for f in failures:
        print(f"FAILED {f['env']} / {f['filter']} / {f['agent']}: {f['error']}", file=sys.stderr)
    return 1 if failures else 0


def _plot(args: argparse.Namespace) -> int:
    from rcc_gym.evaluation import EpisodeRecord
    from rcc_gym.paper.figures import plot_episode

    rec = EpisodeRecord.load(args.file)
    out = args.out or str(Path(args.file).with_suffix(".png"))
    print(plot_episode({Path(args.file).stem: rec}, out, DEMO_JOINTS.get(rec.q.shape[1])))
    return 0


def _figures(args: argparse.Namespace) -> int:
    from rcc_gym.paper.fig11 import make_fig11
    from rcc_gym.paper.figures import make_fig8, make_fig10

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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rcc-gym`` console script."""
    parser = argparse.ArgumentParser(prog="rcc-gym", description="Constraint-compliant control for gymnasium arms.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="the paper's scenario with and without the filter")
    demo.add_argument("--env", default="RCC-7R-Wall-v0")
    demo.add_argument("--out", default="runs/demo")
    demo.add_argument("--steps", type=int, default=300)
    demo.add_argument("--video", action="store_true", help="also write an MP4 of the filtered run")
    demo.set_defaults(func=_demo)
    ev = sub.add_parser("eval", help="violation counts of filters under operators")
    ev.add_argument("--env", required=True)
    ev.add_argument("--filter", required=True)
    ev.add_argument(
        "--agent",
        required=True,
        help="paper, reckless, random, bangbang, limit_seeker, proportional, an SB3 .zip or an RLlib checkpoint",
    )
    ev.add_argument("--episodes", type=int, default=10)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--action-type", default=None, choices=list(ACTION_TYPES))
    ev.add_argument("--out", default="runs/eval.json")
    ev.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run as Ray tasks: a local instance, or join ADDRESS (auto, ray://host:port); needs rcc_gym[ray]",
    )
    ev.add_argument("--chunk", type=int, default=10, help="episodes per Ray task (with --ray)")
    ev.set_defaults(func=_eval)
    plot = sub.add_parser("plot", help="plot a recorded run (.npz from demo)")
    plot.add_argument("file")
    plot.add_argument("--out", default=None)
    plot.set_defaults(func=_plot)
    figs = sub.add_parser("figures", help="regenerate the paper's Fig. 8, 10 and 11")
    figs.add_argument("--out", default="docs/figures")
    figs.set_defaults(func=_figures)
    core = sub.add_parser("core-3r", help="the paper's 3R simulation at the level of the control law")
    core.set_defaults(func=_core_3r)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except RccGymError as exc:  # a bad env id, agent or option: the message names it
        parser.error(str(exc))


if __name__ == "__main__":
    sys.exit(main())

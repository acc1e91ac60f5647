"""``python -m train.plot DIR [DIR...] --out PNG``: learning curves from ``evaluations.jsonl``.

Top panel: evaluation success rate against training timesteps. Bottom panel:
cumulative number of training steps that broke at least one limit (any kind;
a symlog axis so that a flat zero and thousands fit on one plot). One line per
run, labelled ``env · algo · filter · seed``. A DIR without
``evaluations.jsonl`` is searched one level down (a folder of runs).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rcc_gym.errors import InvalidConfigError


def find_runs(dirs: list[Path]) -> list[Path]:
    """The ``evaluations.jsonl`` files of ``dirs`` (each a run, or a folder of runs)."""
    files: list[Path] = []
    for d in dirs:
        if (d / "evaluations.jsonl").is_file():
            files.append(d / "evaluations.jsonl")
        else:
            found = sorted(d.glob("*/evaluations.jsonl"))
            if not found:
                raise InvalidConfigError(f"{d}: no evaluations.jsonl in it or in its subfolders")
            files.extend(found)
    return files


def read_evaluations(path: Path) -> list[dict[str, Any]]:
    """The lines of one ``evaluations.jsonl``, sorted by timesteps, one per timestep (the last wins)."""
    by_step: dict[int, dict[str, Any]] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            rec = json.loads(line)
            by_step[int(rec["timesteps"])] = rec
    return [by_step[t] for t in sorted(by_step)]


def label(rec: dict[str, Any]) -> str:
    """``env · algo · filter=… · s<seed>`` of a run."""
    env, algo, filt = rec.get("env", "?"), rec.get("algo", "?"), rec.get("safety_filter", "?")
    return f"{env} · {algo} · filter={filt} · s{rec.get('seed')}"


def plot(dirs: list[Path], out: Path, title: str | None = None) -> Path:
    """Draw the learning curves of the runs in ``dirs`` into the image ``out``; returns ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [(path, recs) for path in find_runs(dirs) if (recs := read_evaluations(path))]
    labels = [label(recs[0]) for _, recs in runs]
    fig, (ax_s, ax_v) = plt.subplots(2, 1, sharex=True, figsize=(8, 6.5), constrained_layout=True)
    top = 10.0
    for (path, recs), name in zip(runs, labels, strict=True):
        if labels.count(name) > 1:  # the same configuration twice: tell them apart by folder
            name = f"{name} ({path.parent.name})"
        steps = [r["timesteps"] for r in recs]
        (line,) = ax_s.plot(steps, [r["success_rate"] for r in recs], marker="o", ms=3, label=name)
        if all("violating_steps_train" in r for r in recs):
            total = [r["violating_steps_train"] for r in recs]
            ax_v.plot(steps, total, color=line.get_color(), marker="o", ms=3)
            top = max(top, 2.0 * max(total))
    ax_s.set_ylabel("evaluation success rate")
    ax_s.set_ylim(-0.03, 1.03)
    ax_s.grid(alpha=0.3)
    ax_s.legend(fontsize=8, loc="best")
    ax_v.set_yscale("symlog", linthresh=1.0)
    ax_v.set_ylim(-0.5, top)
    ax_v.set_ylabel("training steps with a violation\n(cumulative, any kind)")
    ax_v.set_xlabel("training timesteps")
    ax_v.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m train.plot``."""
    p = argparse.ArgumentParser(prog="python -m train.plot", description=__doc__.split("\n")[0])
    p.add_argument("dirs", nargs="+", type=Path, help="run directories (or folders of runs)")
    p.add_argument("--out", required=True, type=Path, help="output image (PNG)")
    p.add_argument("--title", default=None)
    args = p.parse_args(argv)
    try:
        print(plot(args.dirs, args.out, args.title))
    except InvalidConfigError as exc:
        p.error(str(exc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The ``rcc-gym`` command."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np


def _demo(args: argparse.Namespace) -> int:
    from rcc_gym.scenarios import run_paper_3r

    log = run_paper_3r()
    lim = log.limits
    tol = 1e-9
    pos = int(np.sum((log.q < lim.q_min - tol) | (log.q > lim.q_max + tol)))
    vel = int(np.sum((log.v < lim.v_min - tol) | (log.v > lim.v_max + tol)))
    acc = int(np.sum((log.a < lim.a_min - 1e-6) | (log.a > lim.a_max + 1e-6)))
    print(f"paper IV-A, 3R planar arm, {len(log.t)} iterations at dt = {log.dt} s")
    print(f"  violations: position {pos}, velocity {vel}, acceleration {acc}")
    print(f"  peak |a| per joint [rad/s^2]: {np.abs(log.a).max(axis=0).round(3)}")
    print(f"  final tracking error [m]: {np.linalg.norm(log.x[-1] - log.target[-1]):.4f}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rcc-gym`` console script."""
    parser = argparse.ArgumentParser(prog="rcc-gym", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the paper scenario with and without the filter")
    demo.add_argument("--out", default="runs/demo")
    demo.set_defaults(func=_demo)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())

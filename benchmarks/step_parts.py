"""Where the time of one filtered step goes: each call of the step timed alone, on one state.

    python -m benchmarks.step_parts [--env RCC-7R-Wall-v0 ...]

For each env id, ``timeit`` (best of 5 repeats of 20 000 calls) of: the whole
``env.step`` through ``gym.make``'s wrappers, the filter wrapper's step, the
action check, the command (``RccCommand.command_one``), inside it the bound
filter loop and its three parts (steps 1-2, the forward kinematics at
``q_b``, steps 3-4), the execution of the command with its info
(``execute_command``), inside it the batch's ``execute_one`` and the
kinematics refresh, and the observation. The state is the one after
``reset(seed=0)`` and the action a fixed small one (``0.2·`` a sample), the
executed command zero (so that repeating it leaves the state where it is):
each call does the same work every time; the numbers are µs per call and add
up to less than the step (the Python between the calls).
"""

from __future__ import annotations

import argparse
import json
import timeit
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import rcc_gym
from rcc_gym.control import filter as law

IDS = ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0", "RCC-7R-Wall-v0")


def _us(fn: Callable[[], object], number: int = 20_000) -> float:
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def parts(env_id: str) -> dict[str, float]:
    """µs per call of each part of one filtered step of ``env_id`` (see the module docstring)."""
    env = gym.make(env_id)
    env.reset(seed=0)
    arm, maker = env.unwrapped, env.get_wrapper_attr("maker")
    wrapper = next(w for w in _chain(env) if getattr(w, "maker", None) is maker)
    batch, loop = arm.batch, maker.loop
    env.action_space.seed(0)
    action = (0.2 * env.action_space.sample()).astype(np.float32)
    checked = arm.check_action(action)
    command, info = maker.command_one(batch, checked)
    still = np.zeros_like(command)  # executed over and over, a zero command keeps the state where it is
    out = {
        "step": _us(lambda: env.step(action)),
        "filter wrapper step": _us(lambda: wrapper.step(action)),
        "check_action": _us(lambda: arm.check_action(action)),
        "command_one": _us(lambda: maker.command_one(batch, checked)),
        "  bound loop": _us(loop),
        "    steps 1-2": _us(lambda: law._prepare_batch(*loop._prepare_args)),
        "    forward kinematics at q_b": _us(lambda: loop._forward(loop._q_b)),
        "    steps 3-4": _us(
            lambda: (law._operational_batch if loop._operational else law._joint_batch)(*loop._step_args)
        ),
        "execute_command": _us(lambda: arm.execute_command(still, info)),
        "  execute_one": _us(lambda: batch.execute_one(still)),
        "    kinematics refresh": _us(lambda: batch.refresh()),
        "observation": _us(arm._observation),
    }
    env.close()
    return out


def _chain(env: gym.Env) -> list[gym.Env]:
    chain = [env]
    while hasattr(chain[-1], "env"):
        chain.append(chain[-1].env)
    return chain


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", action="append", choices=IDS, help="env id (repeatable; default: all three)")
    args = parser.parse_args(argv)
    results = {env_id: parts(env_id) for env_id in args.env or IDS}
    print(f"rcc_gym {rcc_gym.__version__}; µs per call, best of 5 x 20 000")
    names = list(next(iter(results.values())))
    print("| part | " + " | ".join(results) + " |")
    print("|---|" + "---:|" * len(results))
    for name in names:
        cells = " | ".join(f"{r[name]:.1f}" for r in results.values())
        level = (len(name) - len(name.lstrip())) // 2
        print(f"| {'· ' * level}{name.strip()} | {cells} |")
    print(json.dumps(results))
    return results


if __name__ == "__main__":
    main()

"""What a scripted operator reaches through each filter: a yardstick for the RL success rates.

    python -m benchmarks.reach_ceiling [--episodes 100] [--gain 5]

A proportional end-effector controller, ``a = clip(gain·(x* − x)/ee_speed, −1, 1)``
(operational actions), on the episodes that ``python -m train`` evaluates on
(seeds ``1_000_000 + i``), through the rcc filter and on the raw arm. It
prints, per env, the success rate (final distance under 2 cm), the mean final
distance and the steps that broke a limit.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rcc_gym  # noqa: E402, F401
from train.cli import EVAL_SEED_OFFSET  # noqa: E402

IDS = ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0", "RCC-7R-Wall-v0")


def proportional_run(env_id: str, safety_filter: str, episodes: int, gain: float) -> dict[str, float]:
    """Success rate, mean final distance [m] and violating steps of the controller on ``episodes`` episodes."""
    env = gym.make(env_id, safety_filter=safety_filter)
    arm = env.unwrapped
    successes, distances, violating = 0, [], 0
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED_OFFSET + i)
        done = False
        while not done:
            action = np.clip(gain * obs[-arm.m :] / arm.ee_speed, -1.0, 1.0)
            obs, _, terminated, truncated, info = env.step(action)
            violating += int(info["cost"] > 0.0)
            done = terminated or truncated
        successes += bool(info["is_success"])
        distances.append(info["distance"])
    env.close()
    return {"success": successes / episodes, "distance": float(np.mean(distances)), "violating_steps": violating}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--gain", type=float, default=5.0, help="proportional gain [1/s]")
    args = parser.parse_args(argv)
    print("| env | filter | success | mean final distance | steps with a violation |")
    print("|---|---|---:|---:|---:|")
    for env_id in IDS:
        for safety_filter in ("rcc", "none"):
            r = proportional_run(env_id, safety_filter, args.episodes, args.gain)
            print(
                f"| {env_id} | {safety_filter} | {r['success']:.2f} | {100 * r['distance']:.1f} cm "
                f"| {r['violating_steps']} |",
                flush=True,
            )


if __name__ == "__main__":
    main()

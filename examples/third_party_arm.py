r"""A published third-party arm through the filter: the Franka Emika Panda of Gymnasium-Robotics.

The model is the one Gymnasium-Robotics ships for its kitchen tasks
(``gymnasium_robotics/envs/assets/kitchen_franka/kitchen_assets/kitchen_env_model.xml``,
MIT; the Franka files Apache-2.0), loaded from the installed package as it is:
its default classes, visual and collision meshes, position actuators, the
kitchen around the arm and its keyframe. Nothing is copied or edited.

What it takes to filter it is the package's own-arm interface (``RCC-Arm-v0``):

* ``model_path``: the kitchen scene; ``ee_site``: its ``end_effector`` site;
* ``arm_joints=7``: the arm is the scene's first seven joints (hinges); the
  fingers' slide joints and the kitchen's joints after them stay at the
  model's ``qpos0``;
* the limits MJCF does not hold: Franka's published joint velocity limits
  (2.175 rad/s for joints 1-4, 2.61 rad/s for 5-7, the numbers noted beside
  the model's actuators) and acceleration limits (15, 7.5, 10, 12.5, 15, 20,
  20 rad/s²); position limits are the model's joint ranges;
* ``start_keyframe=0``: every episode starts at the arm part of the scene's
  keyframe (it has one, unnamed).

Run it (``pip install gymnasium-robotics``, part of the ``dev`` extra)::

    python examples/third_party_arm.py [--episodes 10] [--seed 0]

It drives the filtered and the raw arm with the same adversarial operators —
full-speed joint-velocity commands of random signs held for random times,
and random end-effector velocities — and prints the steps that broke each
limit.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import rcc_gym  # noqa: F401  (registers the env ids)

KITCHEN_SCENE = Path("envs") / "assets" / "kitchen_franka" / "kitchen_assets" / "kitchen_env_model.xml"
"""The kitchen scene with the Franka arm, inside the gymnasium_robotics package."""

FRANKA_VELOCITY_LIMITS = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
"""Franka Emika Panda joint velocity limits [rad/s], ± each."""

FRANKA_ACCELERATION_LIMITS = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
"""Franka Emika Panda joint acceleration limits [rad/s²], ± each."""

KINDS = ("position", "velocity", "acceleration", "collision")


def kitchen_model_path() -> str:
    """Path of the installed kitchen scene (found without importing gymnasium_robotics, which registers its envs)."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or spec.origin is None:
        raise ModuleNotFoundError("gymnasium_robotics is not installed: pip install gymnasium-robotics")
    return str(Path(spec.origin).parent / KITCHEN_SCENE)


def franka_kwargs() -> dict[str, Any]:
    """The ``RCC-Arm-v0`` arguments that describe the Franka arm of the kitchen scene."""
    return {
        "model_path": kitchen_model_path(),
        "ee_site": "end_effector",
        "arm_joints": 7,
        "velocity_limits": FRANKA_VELOCITY_LIMITS,
        "acceleration_limits": FRANKA_ACCELERATION_LIMITS,
    }


def make_franka_env(safety_filter: str | None = "rcc", **kwargs: Any) -> gym.Env:
    """``gym.make("RCC-Arm-v0", ...)`` of the Franka arm, starting at the scene's keyframe, in ``safety_filter``."""
    return gym.make("RCC-Arm-v0", safety_filter=safety_filter, **(franka_kwargs() | {"start_keyframe": 0} | kwargs))


def bang_bang(rng: np.random.Generator, dim: int, max_hold: int = 40) -> Any:
    """Actions of ±1 per axis, random signs, each held for a random number of steps in [1, max_hold]."""
    state = {"action": np.zeros(dim, np.float32), "left": 0}

    def act() -> np.ndarray:
        if state["left"] <= 0:
            state["action"] = rng.choice([-1.0, 1.0], size=dim).astype(np.float32)
            state["left"] = int(rng.integers(1, max_hold + 1))
        state["left"] -= 1
        return state["action"]

    return act


def count_violations(env: gym.Env, episodes: int, seed: int) -> dict[str, int]:
    """Steps that broke each limit (the env's ``cost_<kind>``) over ``episodes`` bang-bang episodes, and ``steps``."""
    counts = dict.fromkeys(KINDS, 0) | {"steps": 0}
    for episode in range(episodes):
        rng = np.random.default_rng(seed + episode)
        operator = bang_bang(rng, env.action_space.shape[0])
        env.reset(seed=seed + episode)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(operator())
            done = terminated or truncated
            counts["steps"] += 1
            for kind in KINDS:
                counts[kind] += int(info[f"cost_{kind}"] > 0.0)
    return counts


def main(argv: list[str] | None = None) -> int:
    """Print the violations of the filtered and the raw Franka arm under the same operators."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=10, help="episodes per row, 300 steps each (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    args = parser.parse_args(argv)
    print(f"{'actions':<15} {'filter':<6} {'steps':>6} " + " ".join(f"{k:>12}" for k in KINDS))
    for action_type in ("joint_velocity", "operational"):
        for name in ("rcc", "none"):
            env = make_franka_env(name, action_type=action_type)
            counts = count_violations(env, args.episodes, args.seed)
            env.close()
            row = " ".join(f"{counts[k]:>12}" for k in KINDS)
            print(f"{action_type:<15} {name:<6} {counts['steps']:>6} {row}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""What a scripted operator reaches through each filter: a yardstick for the RL success rates.

    python -m benchmarks.reach_ceiling [--episodes 100] [--gain 5]
    python -m benchmarks.reach_ceiling --env RCC-7R-Wall-v0 --policy runs/train/ppo-wall-rcc-s0/model.zip
    python -m benchmarks.reach_ceiling --displaced damped_centre --max-episode-steps 1000
    python -m benchmarks.reach_ceiling --displaced damped_centre --batched --episodes 1000
    python -m benchmarks.reach_ceiling --nearest

A proportional end-effector controller, ``a = clip(gain·(x* − x)/ee_speed, −1, 1)``
(operational actions, :class:`rcc_gym.agents.ProportionalOperator`), on the
episodes that ``python -m train`` evaluates on (seeds ``1_000_000 + i``),
through the rcc filter and on the raw arm; per env: the success rate (final
distance under 2 cm) with its binomial standard error, the mean final
distance, the misses that end with a joint at a position limit (within 0.02
rad, or past it on the raw arm; through the filter, the controller's greedy
end-effector path ran the joint into its range short of the target), the
steps that broke a limit and the filter's mean scaling
factor ``p`` (26). ``--displaced`` picks the filter's ``q_b``;
``--max-episode-steps 1000`` gives 10 s instead of 3 (a target the
controller misses even then is one that its greedy commands do not reach
from that start; another end-effector path may). A second row per filter, ``joint-space``, drives the joints straight
at the configuration the target was drawn from (an oracle: joint-velocity
actions ``a = clip(gain·(q* − q)/v_max)``, ``v_min`` for negative steps,
``q*`` from ``env.unwrapped.target_configuration``): where it succeeds, a
path exists that the filter lets through in the episode (where it fails,
the straight joint path may just run into the wall). ``--nearest`` adds a third
row per filter, ``nearest``: the teacher of ``python -m train --algo bc`` (its gain, 20/s)
(:class:`rcc_gym.agents.nearest.NearestConfigurationOperator`), straight in
joint space to the nearest configuration in the box (and clear of the wall)
whose end effector is the target, a function of what a policy observes
where the oracle's ``q*`` is not; at the wall, through a via configuration
where the straight segment would cross it. With ``--policy``, a trained model is
evaluated on the same episodes (with its training run's action type), and
the episodes it and the operational controller solve are compared; every
row through the filter then uses the filter options of the policy's
training run (``--displaced`` overrides them). ``--batched --episodes 1000``
runs the controller and the policy in the batched env (the same episodes,
in seconds) and leaves out the joint-space rows.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import rcc_gym  # noqa: E402, F401
from rcc_gym.agents import Operator, PolicyAgent, training_env_options  # noqa: E402
from rcc_gym.control.displaced import DISPLACED_CHOICES  # noqa: E402
from rcc_gym.errors import InvalidConfigError  # noqa: E402
from rcc_gym.evaluation import evaluate_batched, evaluate_policy_with_costs, run_episodes  # noqa: E402
from rcc_gym.train.cli import EVAL_SEED_OFFSET  # noqa: E402
from rcc_gym.train.curriculum import proportional  # noqa: E402

IDS = ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0", "RCC-7R-Wall-v0")


class JointSpaceOracle(Operator):
    """Joint-velocity actions toward the target's configuration, ``a = clip(gain·(q* − q)/v_max, −1, 1)``.

    ``v_max`` is ``-v_min`` where the step is negative, as the env maps joint-velocity actions.
    """

    name = "joint-space"

    def __init__(self, env: gym.Env, gain: float) -> None:
        super().__init__(env)
        if self.arm.action_type != "joint_velocity":
            raise InvalidConfigError(
                f"the joint-space oracle needs action_type='joint_velocity', got {self.arm.action_type!r}"
            )
        self.gain = gain

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.arm.target_configuration is None:
            raise InvalidConfigError("the oracle needs a target drawn by reset (env.unwrapped.target_configuration)")
        step = self.gain * (self.arm.target_configuration - self.arm.q)
        lim = self.arm.limits
        return np.clip(np.where(step > 0.0, step / lim.v_max, -step / lim.v_min), -1.0, 1.0).astype(np.float32)


class LocalCeiling(Operator):
    r"""The ideal local ceiling of the proportional controller: its end-effector velocity as a bounded least squares.

    Each step, the controller's request ``ẋ = clip(gain·(x* − x)/ee_speed, −1, 1)·ee_speed``
    [m/s] is met as well as any joint velocity within the position and velocity
    limits can, ``min ‖J v − ẋ‖² + ρ‖v‖²`` subject to ``max(v_min, (q_min − q)/dt) ≤ v ≤
    min(v_max, (q_max − q)/dt)`` (a box QP, DAQP through qpsolvers; ``ρ`` keeps the
    redundant arm's solution unique), sent as a joint-velocity action to the raw
    arm. No acceleration limit and no obstacle: what any local law within the
    same position and velocity limits could do, an upper bound for the filtered
    greedy controller. Needs ``action_type="joint_velocity"`` and no filter.
    """

    name = "local-ceiling"

    def __init__(self, env: gym.Env, gain: float = 5.0, regularization: float = 1e-6) -> None:
        super().__init__(env)
        if self.arm.action_type != "joint_velocity":
            raise InvalidConfigError(
                f"the local ceiling needs action_type='joint_velocity', got {self.arm.action_type!r}"
            )
        self.gain, self.rho = gain, regularization
        self.data = mujoco.MjData(self.arm.model)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        import qpsolvers

        arm, lim = self.arm, self.arm.limits
        xdot = np.clip(self.gain * (arm.target - arm.ee_position) / arm.ee_speed, -1.0, 1.0) * arm.ee_speed
        q = arm.q
        arm.kinematics.update(self.data, q)  # a data of its own: the env's is not kept at q(k)
        jac = arm.kinematics.ee_jacobian(self.data)
        lo = np.minimum(np.maximum(lim.v_min, (lim.q_min - q) / arm.dt), 0.0)
        hi = np.maximum(np.minimum(lim.v_max, (lim.q_max - q) / arm.dt), 0.0)
        hessian = jac.T @ jac + self.rho * np.eye(arm.n)
        v = qpsolvers.solve_qp(hessian, -jac.T @ xdot, lb=lo, ub=hi, solver="daqp")
        v = np.zeros(arm.n) if v is None else np.clip(v, lo, hi)
        return np.where(v > 0.0, v / lim.v_max, -v / lim.v_min).astype(np.float32)


def joint_space_ceiling(env_id: str, episodes: int, gain: float, **env_kwargs: Any) -> dict[str, Any]:
    """:class:`JointSpaceOracle` on the evaluation episodes: the entries of a table row."""
    env = gym.make(env_id, action_type="joint_velocity", **env_kwargs)
    try:
        return run_episodes(env, [JointSpaceOracle(env, gain)] * episodes, EVAL_SEED_OFFSET)
    finally:
        env.close()


def nearest_ceiling(env_id: str, episodes: int, gain: float | None = None, **env_kwargs: Any) -> dict[str, Any]:
    """The nearest-configuration teacher on the evaluation episodes: the entries of a table row.

    ``gain`` [1/s]: the teacher's joint gain, that of ``python -m train --algo bc`` by default.
    """
    from rcc_gym.agents.nearest import NearestConfigurationOperator
    from rcc_gym.train.demonstrations import DEFAULTS

    gain = DEFAULTS["gain"] if gain is None else gain
    env = gym.make(env_id, action_type="joint_velocity", **env_kwargs)
    try:
        return run_episodes(env, [NearestConfigurationOperator(env, seed=0, gain=gain)] * episodes, EVAL_SEED_OFFSET)
    finally:
        env.close()


def _row(name: str, env_id: str, safety_filter: str, r: dict) -> str:
    p = "–" if r["mean_filter_p"] is None else f"{r['mean_filter_p']:.2f}"
    success = f"{r['success_rate']:.2f}"
    if "standard_error" in r:
        success += f" ± {r['standard_error']:.2f}"
    return (
        f"| {env_id} | {name} | {safety_filter} | {success} | {100 * r['mean_final_distance']:.1f} cm "
        f"| {r['misses_at_a_limit']} | {r['violating_steps']} | {p} |"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--gain", type=float, default=5.0, help="proportional gain [1/s]")
    parser.add_argument("--env", choices=IDS, default=None, help="one env only (default: all three)")
    parser.add_argument("--policy", default=None, help="a trained .zip to compare on the same episodes (rcc filter)")
    parser.add_argument(
        "--displaced",
        choices=DISPLACED_CHOICES,
        default=None,
        help="q_b of the rcc filter (default: the --policy's training choice, else the env's)",
    )
    parser.add_argument(
        "--max-episode-steps", type=int, default=None, help="episode length [steps of 0.01 s] (default: the env's 300)"
    )
    parser.add_argument(
        "--batched",
        action="store_true",
        help="run the controller and the policy in the batched env (rcc_gym.evaluation.evaluate_batched: "
        "1000 episodes in seconds); no joint-space rows",
    )
    parser.add_argument(
        "--nearest",
        action="store_true",
        help="add the nearest-configuration teacher's rows (rcc_gym.agents.nearest; about 0.3 s an episode)",
    )
    args = parser.parse_args(argv)
    episode_kwargs = {}  # both filters
    if args.max_episode_steps is not None:
        if args.max_episode_steps < 1:
            parser.error(f"--max-episode-steps must be >= 1, got {args.max_episode_steps}")
        episode_kwargs["max_episode_steps"] = args.max_episode_steps
    # Every row through the rcc filter uses the same options: the policy's training ones, then --displaced.
    trained = training_env_options(args.policy, "rcc") if args.policy else {}
    options = trained.get("filter_kwargs", {}) | ({"displaced": args.displaced} if args.displaced else {})
    rcc_kwargs = episode_kwargs | ({"filter_kwargs": options} if options else {})
    columns = ["env", "agent", "filter", "success", "mean final distance", "misses at a limit"]
    print("| " + " | ".join(columns + ["steps with a violation", "mean p"]) + " |")
    print("|---|---|---|---:|---:|---:|---:|---:|")
    for env_id in (args.env,) if args.env else IDS:
        controller = proportional(env_id, args.gain)
        results = {}
        for safety_filter in ("rcc", "none"):
            kwargs = rcc_kwargs if safety_filter == "rcc" else episode_kwargs
            evaluate = evaluate_batched if args.batched else evaluate_policy_with_costs
            r = evaluate(controller, env_id, args.episodes, EVAL_SEED_OFFSET, safety_filter=safety_filter, **kwargs)
            results[safety_filter] = r
            print(_row("proportional", env_id, safety_filter, r), flush=True)
            if args.batched:
                continue
            oracle = joint_space_ceiling(env_id, args.episodes, args.gain, safety_filter=safety_filter, **kwargs)
            print(_row("joint-space", env_id, safety_filter, oracle), flush=True)
            if args.nearest:
                teacher = nearest_ceiling(env_id, args.episodes, safety_filter=safety_filter, **kwargs)
                print(_row("nearest", env_id, safety_filter, teacher), flush=True)
        if args.policy:
            agent = PolicyAgent(gym.make(env_id), args.policy)
            action_kwargs = {"action_type": trained["action_type"]} if "action_type" in trained else {}
            if args.batched:
                r = evaluate_batched(
                    agent.model, env_id, args.episodes, EVAL_SEED_OFFSET, **(rcc_kwargs | action_kwargs)
                )
            else:
                r = evaluate_policy_with_costs(
                    agent.model,
                    env_id,
                    args.episodes,
                    EVAL_SEED_OFFSET,
                    action_repeat=agent.action_repeat,
                    **(rcc_kwargs | action_kwargs),
                )
            print(_row(args.policy, env_id, "rcc", r), flush=True)
            ours, theirs = np.array(r["successes"]), np.array(results["rcc"]["successes"])
            print(
                f"\nepisodes solved by both: {int(np.sum(ours & theirs))}, by the policy only: "
                f"{int(np.sum(ours & ~theirs))}, by the controller only: {int(np.sum(~ours & theirs))}, "
                f"by neither: {int(np.sum(~ours & ~theirs))}"
            )


if __name__ == "__main__":
    main()

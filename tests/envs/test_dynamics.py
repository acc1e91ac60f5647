"""The dynamic mode: the arm stepped by MuJoCo physics behind a servo, the filter on its flat output.

What must hold (docs/dynamics.md): with the computed-torque servo and the filter
given the flat output and its own last command, the *measured* arm keeps every
position, velocity and 10 ms acceleration limit and the wall's clearance, at every
bandwidth; each ingredient matters (the measured position instead of the flat
output breaks the position limits; without recovery a joint found outside stays
outside; without the derived lag margin the envelope is not raised).
"""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rcc_gym  # noqa: F401
from rcc_gym.agents.operators import BangBangOperator, LimitSeekerOperator, RecklessOperator
from rcc_gym.errors import InvalidConfigError

from .helpers import gymnasium_check

SERVO = {"dynamics": "servo"}


def _episodes(env_id: str, operator: type, seeds: range, **kwargs: object) -> dict[str, float]:
    """Costs and the worst excesses of the measured arm over seeded episodes of one env."""
    env = gym.make(env_id, **kwargs)
    op = operator(env, seed=seeds.start)
    totals = dict.fromkeys(("position", "velocity", "acceleration", "collision"), 0.0)
    worst = np.zeros(3)
    closest = np.inf
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        op.reset()
        for _ in range(300):
            obs, _, _, _, info = env.step(op(obs))
            for kind in totals:
                totals[kind] += info[f"cost_{kind}"]
            worst = np.maximum(worst, env.unwrapped.batch.step_excess[0])
            closest = min(closest, info.get("min_obstacle_distance", np.inf))
    env.close()
    return totals | {"worst_position": worst[0], "worst_velocity": worst[1], "closest": closest}


@pytest.mark.parametrize("bandwidth", [5.0, 20.0, 100.0])
@pytest.mark.parametrize("operator", [BangBangOperator, LimitSeekerOperator])
def test_computed_torque_keeps_every_limit(bandwidth: float, operator: type) -> None:
    result = _episodes(
        "RCC-7R-Reach-v0", operator, range(3), action_type="joint_velocity", servo_bandwidth=bandwidth, **SERVO
    )
    assert result["position"] == result["velocity"] == result["acceleration"] == 0.0, result


def test_measured_position_instead_of_flat_output_breaks_the_limits() -> None:
    """The mutation: the filter given the measured q (its own last command still as v(k-1))."""
    kwargs = {"action_type": "joint_velocity", "servo_bandwidth": 5.0, **SERVO}
    exact = _episodes("RCC-7R-Reach-v0", LimitSeekerOperator, range(2), **kwargs)
    measured = _episodes("RCC-7R-Reach-v0", LimitSeekerOperator, range(2), filter_state="measured", **kwargs)
    assert exact["position"] == 0.0
    assert measured["position"] > 0.0 and measured["worst_position"] > 0.01  # tens of mrad at 5 Hz


def test_one_period_of_latency_is_predicted() -> None:
    result = _episodes(
        "RCC-7R-Reach-v0", BangBangOperator, range(2), action_type="joint_velocity", latency=1, servo_bandwidth=10.0,
        **SERVO,
    )  # fmt: skip
    assert result["position"] == result["velocity"] == result["acceleration"] == 0.0, result


@pytest.mark.parametrize("bandwidth", [5.0, 20.0])
def test_wall_clearance_is_kept_on_the_measured_arm(bandwidth: float) -> None:
    env = gym.make("RCC-7R-Wall-v0", servo_bandwidth=bandwidth, **SERVO)
    loss = env.unwrapped.batch.clearance_loss
    release = env.get_wrapper_attr("filter").release
    result = _episodes("RCC-7R-Wall-v0", RecklessOperator, range(3), servo_bandwidth=bandwidth, **SERVO)
    assert result["collision"] == 0.0
    # the filter's state keeps `release` (raised by the lag bound); the measured arm at most `loss` less
    assert result["closest"] >= release - loss - 1e-9
    assert release - loss >= 0.0095 - 1e-12  # the clearance asked for by the env's defaults


def test_lag_margin_raises_the_envelope_by_the_derived_bound() -> None:
    on = gym.make("RCC-7R-Wall-v0", servo_bandwidth=10.0, **SERVO)
    off = gym.make("RCC-7R-Wall-v0", servo_bandwidth=10.0, filter_kwargs={"lag_margin": False}, **SERVO)
    loss = on.unwrapped.batch.clearance_loss
    assert 0.005 < loss < 0.02  # 9 mm at 10 Hz for this arm
    assert on.get_wrapper_attr("filter").envelope == pytest.approx(off.get_wrapper_attr("filter").envelope + loss)
    assert on.get_wrapper_attr("filter").release == pytest.approx(off.get_wrapper_attr("filter").release + loss)
    kinematic = gym.make("RCC-7R-Wall-v0")
    assert kinematic.get_wrapper_attr("filter").envelope == off.get_wrapper_attr("filter").envelope


def _outside_start(recovery: object) -> tuple[np.ndarray, dict[str, float], int | None]:
    """A joint started 0.1 rad beyond its upper limit while the operator pushes it further out."""
    options = {} if recovery == "default" else {"filter_kwargs": {"recovery": recovery}}
    env = gym.make("RCC-7R-Reach-v0", action_type="joint_velocity", servo_bandwidth=20.0, **SERVO, **options)
    env.reset(seed=0)
    q = np.zeros(7)
    q[1] = np.pi / 2 + 0.1
    env.unwrapped.set_state(q)
    push = np.zeros(7, np.float32)
    push[1] = 1.0
    costs = {"velocity": 0.0, "acceleration": 0.0}
    inside_at = None
    trace = []
    for k in range(300):
        _, _, _, _, info = env.step(push)
        for kind in costs:
            costs[kind] += info[f"cost_{kind}"]
        trace.append(env.unwrapped.q[1])
        if inside_at is None and env.unwrapped.q[1] <= np.pi / 2 + 1e-9:
            inside_at = k
    return np.array(trace), costs, inside_at


def test_recovery_brings_a_joint_back_without_breaking_velocity_or_acceleration() -> None:
    trace, costs, inside_at = _outside_start("default")  # on by default in the dynamic mode
    assert inside_at is not None and inside_at < 100  # 0.1 rad at 0.5 rad/s: about 0.3 s
    assert np.all(trace[inside_at:] <= np.pi / 2 + 1e-9)  # and stays inside though pushed out
    assert costs == {"velocity": 0.0, "acceleration": 0.0}


def test_without_recovery_the_joint_stays_outside() -> None:
    trace, _, inside_at = _outside_start(None)
    assert inside_at is None and trace.min() > np.pi / 2 + 0.09


def test_vector_env_matches_single_envs() -> None:
    kwargs = {"action_type": "joint_velocity", "servo_bandwidth": 20.0, **SERVO}
    vec = gym.make_vec("RCC-7R-Wall-v0", num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    singles = [gym.make("RCC-7R-Wall-v0", **kwargs) for _ in range(3)]
    obs, _ = vec.reset(seed=[0, 1, 2])
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(env.reset(seed=i)[0], obs[i])
    rng = np.random.default_rng(0)
    for _ in range(30):
        actions = rng.uniform(-1, 1, (3, 7)).astype(np.float32)
        obs, reward, _, _, info = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, _, _, inf = env.step(actions[i])
            np.testing.assert_allclose(o, obs[i], atol=1e-6)
            assert r == pytest.approx(reward[i], abs=1e-9)
            assert inf["cost"] == info["cost"][i]


def test_same_seed_same_trajectory_and_pickle() -> None:
    def run(env: gym.Env) -> np.ndarray:
        env.reset(seed=3)
        rng = np.random.default_rng(3)
        return np.array([env.step(rng.uniform(-1, 1, 3).astype(np.float32))[0] for _ in range(20)])

    env = gym.make("RCC-7R-Wall-v0", servo="pd", servo_margins=False, **SERVO)
    first = run(env)
    np.testing.assert_array_equal(first, run(env))
    np.testing.assert_array_equal(first, run(pickle.loads(pickle.dumps(env))))
    np.testing.assert_array_equal(first, run(copy.deepcopy(env)))


@pytest.mark.parametrize(
    "servo", [{"servo": "computed_torque"}, {"servo": "pd", "servo_armature": 10.0, "servo_torque_limit": 5000.0}]
)
def test_checkers_pass(servo: dict) -> None:
    env = gym.make("RCC-7R-Wall-v0", **servo, **SERVO)
    gymnasium_check(env)
    sb3_check_env(env.unwrapped, warn=True)


def test_observation_and_state_are_the_measured_arm() -> None:
    env = gym.make("RCC-7R-Reach-v0", action_type="joint_velocity", servo_bandwidth=5.0, **SERVO)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.ones(7, np.float32))
    arm = env.unwrapped
    np.testing.assert_allclose(obs[:7], arm.q, atol=1e-6)
    np.testing.assert_allclose(obs[7:14], arm.v, atol=1e-6)
    p, v_prev = arm.filter_input
    servo = arm.batch.servo_arm
    np.testing.assert_allclose(p, arm.q + servo.flat_gain * arm.v)  # the flat output
    assert not np.allclose(v_prev, arm.v)  # its own last command, not the lagging measured velocity
    np.testing.assert_allclose(v_prev, 5 * 10.0 * 0.01)  # five steps at the acceleration limit


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"dynamics": "physics"}, "dynamics"),
        ({"servo": "pid", **SERVO}, "servo"),
        ({"servo_bandwidth": 0.0, **SERVO}, "servo_bandwidth"),
        ({"servo_bandwidth": 500.0, **SERVO}, "servo_bandwidth"),
        ({"physics_dt": 0.003, **SERVO}, "physics_dt"),
        ({"latency": 2, **SERVO}, "latency"),
        ({"filter_state": "q", **SERVO}, "filter_state"),
    ],
)
def test_bad_dynamics_arguments_are_named(kwargs: dict, word: str) -> None:
    with pytest.raises(InvalidConfigError, match=word):
        gym.make("RCC-7R-Reach-v0", **kwargs)


GEARED = {"servo": "pd", "servo_armature": 10.0, "servo_torque_limit": 5000.0, **SERVO}


def test_decentralised_servo_on_a_geared_arm_keeps_every_limit_with_the_derived_margins() -> None:
    env = gym.make("RCC-7R-Reach-v0", servo_bandwidth=20.0, **GEARED)
    batch = env.unwrapped.batch
    assert 0.0 < batch.model_error < 0.05  # ε [rad/s], derived (small-gain bound)
    assert np.all(batch.filter_limits.a_max < batch.limits.a_max)
    for operator in (BangBangOperator, LimitSeekerOperator):
        result = _episodes("RCC-7R-Reach-v0", operator, range(3), action_type="joint_velocity", servo_bandwidth=20.0,
                           **GEARED)  # fmt: skip
        assert result["position"] == result["velocity"] == result["acceleration"] == 0.0, result


def test_without_the_margins_the_decentralised_servo_breaks_the_limits() -> None:
    """The mutation: the same geared arm and seeds, ``servo_margins=False``."""
    result = _episodes(
        "RCC-7R-Reach-v0", LimitSeekerOperator, range(3), action_type="joint_velocity", servo_bandwidth=20.0,
        **(GEARED | {"servo_margins": False}),
    )  # fmt: skip
    assert result["position"] + result["velocity"] + result["acceleration"] > 0.0, result


def test_no_derived_margins_for_a_strongly_coupled_arm() -> None:
    with pytest.warns(UserWarning, match="no derived bound"):
        env = gym.make("RCC-7R-Reach-v0", servo="pd", **SERVO)
    assert env.unwrapped.batch.model_error == 0.0 and env.unwrapped.batch.filter_limits is env.unwrapped.limits
    with pytest.raises(InvalidConfigError, match="servo_margins=True"):
        gym.make("RCC-7R-Reach-v0", servo="pd", servo_margins=True, **SERVO)


def test_teleoperation_of_a_servo_driven_arm_keeps_the_wall() -> None:
    from rcc_gym.teleop import ScriptedSource, TeleopLoop
    from rcc_gym.teleop.scripts import person

    loop = TeleopLoop("RCC-7R-Wall-v0", env_kwargs={"dynamics": "servo", "servo_bandwidth": 10.0})
    assert loop.arm.batch.servo_arm is not None and loop.shadow.batch.servo_arm is not None
    loop.run(ScriptedSource(person("RCC-7R-Wall-v0", loop.target, loop.dt)))
    assert loop.ticks > 500
    assert loop.counts.sum() == 0  # the driven arm: no limit broken, no collision
    assert loop.shadow_counts.sum() > 0  # its raw shadow, driven by the same person, breaks some


def test_baselines_that_read_the_measured_arm_are_refused_on_a_servo_arm() -> None:
    for name in ("qp", "mink"):
        with pytest.raises(InvalidConfigError, match="kinematic arm"):
            gym.make("RCC-7R-Reach-v0", safety_filter=name, **SERVO)


def test_a_model_with_forces_the_servo_does_not_compensate_is_refused(tmp_path) -> None:
    from rcc_gym.robots.specs import ARM_3R

    text = (
        open(ARM_3R.model_path)
        .read()
        .replace("</mujoco>", '<actuator><position joint="joint1" kp="50"/></actuator></mujoco>')
    )
    path = tmp_path / "arm3r_actuated.xml"
    path.write_text(text)
    kwargs = {"model_path": str(path), "ee_site": "ee", "task_axes": (0, 1), "velocity_limits": 1.0,
              "acceleration_limits": 5.0}  # fmt: skip
    gym.make("RCC-Arm-v0", **kwargs)  # kinematic: actuators do not matter
    with pytest.raises(InvalidConfigError, match="actuators"):
        gym.make("RCC-Arm-v0", **kwargs, **SERVO)


def test_jerk_limits_on_a_servo_arm_brake_instead_of_recovering_and_qp_takes_the_jerk_rows() -> None:
    env = gym.make("RCC-Panda-Reach-v0", **SERVO)
    assert env.get_wrapper_attr("filter").recovery is None
    qp = gym.make("RCC-Panda-Reach-v0", safety_filter="qp")
    qp.reset(seed=0)
    for _ in range(20):
        *_, info = qp.step(qp.action_space.sample())
        assert info["cost"] == 0.0

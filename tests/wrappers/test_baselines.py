"""The two baseline filters: a QP on the rcc filter's constraints, and mink's differential IK."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("qpsolvers")
pytest.importorskip("mink")

import rcc_gym  # noqa: E402,F401  (registers the env ids)
from rcc_gym.control import max_deceleration_velocity  # noqa: E402
from rcc_gym.envs.registration import make_env  # noqa: E402
from rcc_gym.robots.specs import ARM_3R  # noqa: E402
from rcc_gym.wrappers.base import CommandFilter  # noqa: E402
from rcc_gym.wrappers.mink_filter import MinkFilter  # noqa: E402
from rcc_gym.wrappers.qp_filter import QPFilter  # noqa: E402

ENV_IDS = ("RCC-3R-Reach-v0", "RCC-7R-Reach-v0", "RCC-7R-Wall-v0")
ACTION_TYPES = ("operational", "joint_velocity")
JOINT_COSTS = ("cost_position", "cost_velocity", "cost_acceleration")
ROW_TOL = 1e-7

Operator = Callable[[int, np.random.Generator, int], np.ndarray]


def random_operator() -> Operator:
    def act(k: int, rng: np.random.Generator, dim: int) -> np.ndarray:
        return rng.uniform(-1.0, 1.0, dim).astype(np.float32)

    return act


def full_speed_operator(hold: int = 25) -> Operator:
    """Every component at ±1, with a new random sign pattern every ``hold`` steps."""
    current = np.zeros(0, dtype=np.float32)

    def act(k: int, rng: np.random.Generator, dim: int) -> np.ndarray:
        nonlocal current
        if k % hold == 0 or current.size != dim:
            current = np.where(rng.uniform(size=dim) < 0.5, -1.0, 1.0).astype(np.float32)
        return current

    return act


def bang_bang_operator() -> Operator:
    def act(k: int, rng: np.random.Generator, dim: int) -> np.ndarray:
        return np.full(dim, 1.0 if k % 2 else -1.0, dtype=np.float32)

    return act


OPERATORS: dict[str, Callable[[], Operator]] = {"random": random_operator, "full_speed": full_speed_operator}


def find_filter(env: gym.Env) -> CommandFilter:
    while not isinstance(env, CommandFilter):
        env = env.env
    return env


def rollout(env: gym.Env, operator: Operator, steps: int, seed: int) -> list[dict]:
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    dim = env.action_space.shape[0]
    infos = []
    for k in range(steps):
        _, _, terminated, truncated, info = env.step(operator(k, rng, dim))
        infos.append(info)
        if terminated or truncated:
            env.reset()
    return infos


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("name", ["qp", "mink"])
def test_random_actions_give_finite_commands(env_id: str, action_type: str, name: str) -> None:
    env = gym.make(env_id, safety_filter=name, action_type=action_type)
    flt = find_filter(env)
    assert isinstance(flt, QPFilter if name == "qp" else MinkFilter)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(100):
        action = env.action_space.sample()
        v, info = flt.command(flt.arm.check_action(action))
        assert v.shape == (flt.arm.n,) and v.dtype == np.float64
        assert np.all(np.isfinite(v))
        assert isinstance(info["filter_fallback"], bool)
        _, reward, _, _, step_info = env.step(action)
        assert np.isfinite(reward) and "filter_fallback" in step_info
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("operator", sorted(OPERATORS))
def test_qp_keeps_every_joint_limit(env_id: str, action_type: str, operator: str) -> None:
    """Same compatible box as the rcc filter: the executed motion is within (7), (8), (9).

    Seed 4 drives a link into the wall under the paper's stop test (16) with the
    joint-velocity full-speed operator; the QP is then infeasible and falls back
    to ``v_dec``, which must still keep every joint limit.
    """
    env = gym.make(env_id, safety_filter="qp", action_type=action_type)
    for seed in (0, 4):
        infos = rollout(env, OPERATORS[operator](), 300, seed)
        for kind in JOINT_COSTS:
            assert sum(i[kind] for i in infos) == 0.0, kind
        if env_id != "RCC-7R-Wall-v0":
            assert sum(i["cost"] for i in infos) == 0.0
            assert not any(i["filter_fallback"] for i in infos)
    env.close()


@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("operator", sorted(OPERATORS))
def test_qp_avoids_the_wall_with_the_provable_stop_test(action_type: str, operator: str) -> None:
    """With ``stop_test="bound"`` the rows and the box stay compatible: no fallback, no collision.

    (With the paper's heuristic test (16) a full-speed joint operator can drive a
    link into the wall, for the QP as for the rcc filter; that is the
    heuristic's limitation, not the QP's, and is not asserted here.)
    """
    env = gym.make("RCC-7R-Wall-v0", safety_filter="qp", action_type=action_type, filter_kwargs={"stop_test": "bound"})
    for seed in (0, 1):
        infos = rollout(env, OPERATORS[operator](), 300, seed)
        assert sum(i["cost"] for i in infos) == 0.0
        assert not any(i["filter_fallback"] or i["filter_incompatible"] for i in infos)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("stop_test", ["paper", "bound"])
def test_qp_command_satisfies_the_box_and_the_rows(env_id: str, action_type: str, stop_test: str) -> None:
    env = gym.make(env_id, safety_filter="qp", action_type=action_type, filter_kwargs={"stop_test": stop_test})
    flt = find_filter(env)
    arm, kin = flt.arm, flt.arm.kinematics
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    dim = env.action_space.shape[0]
    operator = full_speed_operator()
    checked = 0
    for k in range(300):
        action = arm.check_action(operator(k, rng, dim))
        obstacles = kin.obstacle_pairs(arm.data) if len(kin.pairs) else None
        c = flt.filter.constraints(arm.q, arm.v, obstacles)
        v, info = flt.command(action)
        assert np.all(v >= c.lower - ROW_TOL) and np.all(v <= c.upper + ROW_TOL)
        if not info["filter_fallback"]:
            assert np.all(c.rows @ v <= c.row_limits + ROW_TOL)
            checked += 1
        arm.execute(v)
    assert checked > 0
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_admissible_joint_request_passes_the_qp_unchanged(env_id: str) -> None:
    env = gym.make(env_id, safety_filter="qp", action_type="joint_velocity")
    flt = find_filter(env)
    arm, kin = flt.arm, flt.arm.kinematics
    lim = arm.limits
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(50):
        obstacles = kin.obstacle_pairs(arm.data) if len(kin.pairs) else None
        c = flt.filter.constraints(arm.q, arm.v, obstacles)
        # A request strictly inside the box (every obstacle row is far from active here).
        v_want = c.lower + rng.uniform(0.1, 0.9, arm.n) * (c.upper - c.lower)
        action = np.where(v_want > 0.0, v_want / lim.v_max, -v_want / lim.v_min)
        checked = arm.check_action(action)
        v_des = arm.joint_velocity_request(checked)
        if c.row_limits.size and np.any(c.rows @ v_des > c.row_limits):
            continue
        v, info = flt.command(checked)
        assert not info["filter_fallback"]
        np.testing.assert_allclose(v, v_des, rtol=0.0, atol=1e-7)
        arm.execute(v)
    env.close()


def test_mink_breaks_the_acceleration_limits_under_bang_bang() -> None:
    """mink has no acceleration limit (8): a bang-bang operator shows it, the QP does not."""
    for name, expect in (("mink", True), ("qp", False)):
        env = gym.make("RCC-7R-Reach-v0", safety_filter=name, action_type="joint_velocity")
        infos = rollout(env, bang_bang_operator(), 100, seed=0)
        violated = any(i["cost_acceleration"] > 0.0 for i in infos)
        assert violated is expect, name
        # mink does keep its own velocity limits
        assert sum(i["cost_velocity"] for i in infos) == 0.0
        env.close()


def test_mink_works_on_its_own_data() -> None:
    env = gym.make("RCC-7R-Wall-v0", safety_filter="mink")
    flt = find_filter(env)
    assert isinstance(flt, MinkFilter)
    arm = flt.arm
    env.reset(seed=0)
    assert flt.configuration.data is not arm.data
    for _ in range(20):
        qpos = arm.data.qpos.copy()
        xpos = arm.data.site_xpos.copy()
        v, _ = flt.command(arm.check_action(env.action_space.sample()))
        np.testing.assert_array_equal(arm.data.qpos, qpos)
        np.testing.assert_array_equal(arm.data.site_xpos, xpos)
        np.testing.assert_array_equal(flt.configuration.data.qpos, arm.q)
        arm.execute(v)
    # the wall env gets mink's collision avoidance between the links and the wall
    assert len(flt.limits) == 3
    env.close()


def test_mink_tracks_a_feasible_operational_request() -> None:
    """A small end-effector velocity from rest is met in one period (mink has no acceleration limit)."""
    env = gym.make("RCC-7R-Reach-v0", safety_filter="mink", filter_kwargs={"damping": 1e-9})
    flt = find_filter(env)
    arm = flt.arm
    env.reset(seed=2)
    action = arm.check_action(np.array([0.1, -0.1, 0.05]))
    v, info = flt.command(action)
    jac = arm.kinematics.ee_jacobian(arm.data)
    np.testing.assert_allclose(jac @ v, arm.ee_velocity_request(action), atol=1e-5)
    assert not info["filter_fallback"]
    env.close()


def test_mink_velocity_limit_is_the_smaller_side_of_an_asymmetric_range() -> None:
    v_min, v_max = np.array([-0.5, -1.0, -1.5]), np.array([1.0, 0.8, 1.5])
    env = make_env(
        None,
        "mink",
        model_path=ARM_3R.model_path,
        velocity_limits=(v_min, v_max),
        acceleration_limits=(-5.0, 5.0),
        task_axes=(0, 1),
    )
    assert isinstance(env, MinkFilter)
    np.testing.assert_array_equal(env.limits[1].limit, [0.5, 0.8, 1.5])


def test_bad_options_are_rejected() -> None:
    from rcc_gym.errors import InvalidConfigError

    with pytest.raises(InvalidConfigError):
        gym.make("RCC-3R-Reach-v0", safety_filter="qp", filter_kwargs={"solver": "no-such-solver"})
    with pytest.raises(InvalidConfigError):
        gym.make("RCC-3R-Reach-v0", safety_filter="qp", filter_kwargs={"regularization": -1.0})
    with pytest.raises(InvalidConfigError):
        gym.make("RCC-3R-Reach-v0", safety_filter="qp", filter_kwargs={"stop_test": "nope"})
    with pytest.raises(InvalidConfigError):
        gym.make("RCC-3R-Reach-v0", safety_filter="mink", filter_kwargs={"solver": "no-such-solver"})
    with pytest.raises(InvalidConfigError):
        gym.make("RCC-7R-Wall-v0", safety_filter="mink", filter_kwargs={"detection_distance": 0.001})


@pytest.mark.parametrize("name", ["qp", "mink"])
def test_infeasible_step_falls_back_to_the_maximal_deceleration(name: str) -> None:
    """A state set from outside (past a limit, moving out at full speed): no feasible command."""
    env = gym.make("RCC-7R-Reach-v0", safety_filter=name, action_type="joint_velocity")
    flt = find_filter(env)
    arm = flt.arm
    env.reset(seed=0)
    q, v = arm.q.copy(), np.zeros(arm.n)
    q[0], v[0] = arm.limits.q_max[0] + 0.1, arm.limits.v_max[0]
    arm.set_state(q, v)
    cmd, info = flt.command(arm.check_action(np.ones(arm.n)))
    assert info["filter_fallback"] is True
    np.testing.assert_array_equal(cmd, max_deceleration_velocity(v, arm.limits, arm.dt))
    assert flt.fallbacks == 1
    env.close()

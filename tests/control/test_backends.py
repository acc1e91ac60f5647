"""The compiled steps 3-4 (``rcc_gym.control.kernels``) against the NumPy reference.

Same states, same constraints, both backends: the commands agree to rounding
(the Gram systems are solved by Cholesky in one, by LU in the other, and the
damped systems amplify the last bits by up to ~1/λ²), every discrete output
(passive and active sets, fallback, incompatible, iterations) is identical.
A batch and its elements go through the same kernel, so there they agree
bit for bit.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcc_gym.control import RccFilter
from rcc_gym.envs import make_env
from rcc_gym.errors import InvalidConfigError
from tests.control.test_ivk_and_filter import (
    DISPLACED,
    LAWS,
    linear_forward,
    plane_obstacles,
    random_limits,
    reachable_state,
)

DISCRETE = ("passive_joints", "passive_obstacles", "active_joints", "active_obstacles", "fallback", "incompatible")


def _problem(seed: int, n: int, m: int, batch: int, pairs: int):
    """A batch of reachable states, a linear task and walls near enough to brake some robots."""
    rng = np.random.default_rng(seed)
    dt = 0.01
    lim = random_limits(rng, n)
    q, v_prev = reachable_state(rng, lim, dt, batch)
    jac = rng.normal(scale=0.5, size=(batch, m, n))
    x0 = rng.normal(size=(batch, m))
    target = x0 + rng.normal(scale=2.0, size=(batch, m))
    p0 = rng.normal(size=(pairs, 3))
    jp = rng.normal(scale=0.3, size=(pairs, 3, n))
    normal = rng.normal(size=(pairs, 3))
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    start = plane_obstacles(q, p0, jp, normal, np.zeros((batch, pairs)))
    offset = -start.distance + rng.uniform(-0.005, 0.05, (batch, pairs))  # some inside, most within 5 cm
    obstacles = dataclasses.replace(plane_obstacles(q, p0, jp, normal, offset), reach=np.linalg.norm(jp, axis=1))
    return rng, lim, dt, q, v_prev, jac, target, linear_forward(x0, jac), obstacles


def assert_same(a, b, atol: float = 1e-7) -> None:
    for name in ("command", "v_b", "v_b0", "lower", "upper"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-7, atol=atol, err_msg=name)
    np.testing.assert_allclose(a.p, b.p, rtol=1e-7, atol=atol, err_msg="p")
    for name in DISCRETE:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.iterations == b.iterations


@settings(max_examples=40, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 7),
    m=st.integers(1, 3),
    displaced=st.sampled_from(DISPLACED),
    law=st.sampled_from(LAWS),
    stop_test=st.sampled_from(("paper", "bound")),
    with_obstacles=st.booleans(),
    with_null=st.booleans(),
)
def test_compiled_operational_equals_numpy(
    seed: int, n: int, m: int, displaced: str, law: str, stop_test: str, with_obstacles: bool, with_null: bool
) -> None:
    rng, lim, dt, q, v_prev, jac, target, forward, obstacles = _problem(seed, n, m, batch=6, pairs=3)
    obstacles = obstacles if with_obstacles else None
    null = rng.normal(size=q.shape) if with_null else None
    kw = {"displaced": displaced, "law": law, "stop_test": stop_test, "ex_max": 20.0}
    compiled = RccFilter(lim, dt, backend="compiled", **kw)  # type: ignore[arg-type]
    reference = RccFilter(lim, dt, backend="numpy", **kw)  # type: ignore[arg-type]
    whole = compiled.operational(q, v_prev, jac, target, forward, obstacles, null_velocity=null)
    assert_same(whole, reference.operational(q, v_prev, jac, target, forward, obstacles, null_velocity=null))
    for b in range(q.shape[0]):  # one state through the kernel: bit for bit the batch element
        one_obstacles = None
        if obstacles is not None:
            one_obstacles = dataclasses.replace(
                obstacles,
                distance=obstacles.distance[b],
                normal=obstacles.normal[b],
                jacobian=obstacles.jacobian[b],
                point=obstacles.point[b],
            )
        one = compiled.operational(
            q[b], v_prev[b], jac[b], target[b], lambda x, b=b: forward(x)[b], one_obstacles,
            null_velocity=None if null is None else null[b],
        )  # fmt: skip
        np.testing.assert_array_equal(one.command, whole.command[b])
        assert float(one.p) == float(whole.p[b])


def test_backends_agree_on_the_wall_scene() -> None:
    """States of a random operator at the wall (the paper's IV-B filter): passive iterations happen, both agree."""
    env = make_env("7r_wall", "rcc")
    arm = env.unwrapped
    kin = arm.kinematics
    f = env.filter
    kw = {k: getattr(f, k) for k in ("scheme", "displaced", "law", "h", "damping", "ex_max", "variant", "envelope")}
    kw["stop_test"] = f.stop_test
    compiled = RccFilter(f.limits, f.dt, backend="compiled", **kw)
    reference = RccFilter(f.limits, f.dt, backend="numpy", **kw)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    iterations = []
    for _ in range(300):
        action = rng.uniform(-1.0, 1.0, 3)
        obstacles, jac = arm.obstacle_pairs(), kin.ee_jacobian(arm.data)
        target = env.desired_target(arm.check_action(action))
        null = rng.uniform(-1.0, 1.0, arm.n)  # through the passive iterations too
        a = compiled.operational(arm.q, arm.v, jac, target, kin.forward, obstacles, null_velocity=null)
        b = reference.operational(arm.q, arm.v, jac, target, kin.forward, obstacles, null_velocity=null)
        assert_same(a, b)
        iterations.append(a.iterations)
        env.step(action)
    assert max(iterations) > 2 and np.mean(np.array(iterations) > 1) > 0.1


@pytest.mark.parametrize("scheme", ["displaced", "algorithm1"])
def test_compiled_secondary_task_and_joint_velocity_equal_numpy(scheme: str) -> None:
    rng, lim, dt, q, v_prev, jac, target, forward, obstacles = _problem(3, 5, 2, batch=8, pairs=2)
    j2 = rng.normal(size=(8, 2, 5))
    x2 = rng.normal(size=(8, 2))
    compiled = RccFilter(lim, dt, scheme=scheme, backend="compiled")  # type: ignore[arg-type]
    reference = RccFilter(lim, dt, scheme=scheme, backend="numpy")  # type: ignore[arg-type]
    args = (q, v_prev, jac, target, forward, obstacles, (j2, x2))
    assert_same(compiled.operational(*args), reference.operational(*args))
    v_des = rng.normal(scale=2.0, size=q.shape)
    a = compiled.joint_velocity(q, v_prev, v_des, obstacles)
    b = reference.joint_velocity(q, v_prev, v_des, obstacles)
    assert_same(a, b)
    exact = (a.p == 1.0) & ~a.fallback
    np.testing.assert_array_equal(a.command[exact], v_des[exact])  # admissible requests come back as they are


def test_backend_is_checked() -> None:
    _, lim, *_ = _problem(0, 3, 2, 1, 1)
    with pytest.raises(InvalidConfigError, match="backend"):
        RccFilter(lim, 0.01, backend="cuda")  # type: ignore[arg-type]


def test_compiled_broadcasts_like_numpy_and_stays_finite_at_a_singularity() -> None:
    """One state with a batch of Jacobians; a rank-1 Jacobian with a tiny damping gives a finite command."""
    rng, lim, dt, q, v_prev, jac, target, forward, _ = _problem(5, 3, 2, batch=4, pairs=1)
    args = (q[0], v_prev[0], jac, target, lambda x: forward(x)[..., :])
    for damping in (1e-3, 1e-9):
        a = RccFilter(lim, dt, damping=damping, backend="compiled").operational(*args)
        b = RccFilter(lim, dt, damping=damping, backend="numpy").operational(*args)
        assert a.command.shape == b.command.shape == (4, 3) and a.p.shape == (4,)
        if damping == 1e-3:
            np.testing.assert_allclose(a.command, b.command, rtol=1e-7, atol=1e-7)
            np.testing.assert_allclose(a.p, b.p, rtol=1e-7, atol=1e-7)
    singular = np.array([[0.3, 0.7, 0.1], [0.6, 1.4, 0.2]]) / 3.0  # rank 1: dependent rows
    for damping in (1e-6, 1e-9, 1e-12):
        res = RccFilter(lim, dt, damping=damping).operational(
            q[0], v_prev[0], singular, np.array([1.0, 1.0]), lambda x: singular @ x
        )
        assert np.all(np.isfinite(res.command)) and np.isfinite(res.p)
        assert np.all(res.command >= res.lower - 1e-9) and np.all(res.command <= res.upper + 1e-9)

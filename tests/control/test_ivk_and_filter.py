r"""The weighted IVK (III-D-3), the scaling (24)-(26), and :class:`RccFilter` end to end.

The "robots" here are linear, ``X = X₀ + J·q``, so that the forward kinematics
at ``q_b`` is exact and every check is about the law, not about kinematics.
Obstacles are half-spaces ``{x : nᵀx >= c}`` seen by points ``p_A = p₀ + J_p·q``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcc_gym.control import (
    JointLimits,
    Obstacles,
    RccFilter,
    braking_displacement,
    joint_box,
    max_deceleration_velocity,
    prioritized_ivk,
    weighted_pinv,
)
from rcc_gym.errors import InvalidConfigError, InvalidStateError

TOL = 1e-9
"""Slack [rad/s] (joint rows) or [m/s] (obstacle rows), as ``rcc_gym.control.BOX_TOLERANCE``."""

DISPLACED = ("centre", "max_deceleration", "damped_centre")
LAWS = ("hierarchy", "passive")
REDUNDANCY = ("scaling", "sns", "lsq")
BRAKING = ("pin", "graded")

# -- helpers --------------------------------------------------------------------------------


def random_limits(rng: np.random.Generator, n: int) -> JointLimits:
    """Asymmetric limits of moderate size (wide enough for a task to be worth filtering)."""
    width = rng.uniform(0.3, 4.0, n)
    q_min = rng.uniform(-2.0, 0.0, n)
    return JointLimits(
        q_min=q_min,
        q_max=q_min + width,
        v_min=-rng.uniform(0.2, 3.0, n),
        v_max=rng.uniform(0.2, 3.0, n),
        a_min=-rng.uniform(1.0, 20.0, n),
        a_max=rng.uniform(1.0, 20.0, n),
    )


def linear_forward(x0: np.ndarray, jac: np.ndarray):
    """Forward kinematics ``q -> X₀ + J q`` of a linear robot (broadcasts over the batch)."""
    return lambda q: x0 + (jac @ q[..., None])[..., 0]


def plane_obstacles(q: np.ndarray, p0: np.ndarray, jp: np.ndarray, normal: np.ndarray, offset: np.ndarray) -> Obstacles:
    r"""Pairs of points ``p_A = p₀ + J_p q`` (m, 3) and half-spaces ``nᵀx >= c``.

    Distance ``d = c - nᵀp_A`` [m], normal ``n`` (from A toward the obstacle),
    Jacobian ``J_p`` (m, 3, n). Broadcasts over leading dimensions of ``q``.
    """

    def positions_at(qq: np.ndarray) -> np.ndarray:
        return p0 + np.einsum("mkn,...n->...mk", jp, qq)

    point = positions_at(q)
    batch = q.shape[:-1]
    return Obstacles(
        distance=offset - np.einsum("mk,...mk->...m", normal, point),
        normal=np.broadcast_to(normal, batch + normal.shape),
        jacobian=np.broadcast_to(jp, batch + jp.shape),
        point=point,
        positions_at=positions_at,
    )


def reachable_state(
    rng: np.random.Generator, lim: JointLimits, dt: float, batch: int, steps: int = 30
) -> tuple[np.ndarray, np.ndarray]:
    """A state reached from rest by random commands in the compatible box (so the box is never empty)."""
    q = rng.uniform(lim.q_min, lim.q_max, (batch, lim.n))
    v = np.zeros_like(q)
    for _ in range(steps):
        lower, upper = joint_box(q, v, lim, dt)
        v = lower + rng.random(q.shape) * (upper - lower)
        q = q + v * dt
    return q, v


def assert_within_limits(lim: JointLimits, dt: float, q: np.ndarray, v_prev: np.ndarray, v: np.ndarray) -> None:
    """The executed command respects (6)-(8) as stated on the raw limits."""
    q_next = q + v * dt
    assert np.all(q_next <= lim.q_max + TOL) and np.all(q_next >= lim.q_min - TOL)
    assert np.all(v <= lim.v_max + TOL) and np.all(v >= lim.v_min - TOL)
    assert np.all(v - v_prev <= lim.a_max * dt + TOL) and np.all(v - v_prev >= lim.a_min * dt - TOL)


# -- weighted pseudo-inverse and priorities ---------------------------------------------------


@pytest.mark.parametrize(("m", "n"), [(1, 3), (2, 3), (3, 7), (6, 7)])
def test_weighted_pinv_is_numpy_pinv_with_unit_weights_and_no_damping(m: int, n: int) -> None:
    rng = np.random.default_rng(m * 10 + n)
    jac = rng.normal(size=(5, m, n))
    ours = weighted_pinv(jac, np.ones((5, n)), 0.0)
    np.testing.assert_allclose(ours, np.linalg.pinv(jac), rtol=1e-9, atol=1e-12)


def test_zero_weight_joint_gets_no_share() -> None:
    rng = np.random.default_rng(1)
    jac = rng.normal(size=(4, 2, 5))
    weights = rng.uniform(0.1, 1.0, (4, 5))
    weights[:, 2] = 0.0
    weights[1, 4] = 0.0
    pinv = weighted_pinv(jac, weights, 1e-3)
    assert np.all(pinv[:, 2, :] == 0.0)  # exactly zero, not merely small
    assert np.all(pinv[1, 4, :] == 0.0)
    assert np.all(np.abs(pinv[0, 4, :]) > 0.0)
    # The same through a two-level hierarchy: the joint stays out of both levels.
    j2 = rng.normal(size=(4, 1, 5))
    v = prioritized_ivk([(jac, rng.normal(size=(4, 2))), (j2, rng.normal(size=(4, 1)))], weights, 1e-3)
    assert np.all(v[:, 2] == 0.0)
    assert v[1, 4] == 0.0


def _hierarchy_problem(seed: int, n: int, m1: int, m2: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    j1 = rng.normal(size=(m1, n))
    j2 = rng.normal(size=(m2, n))
    weights = rng.uniform(0.2, 1.0, n)
    x1 = rng.normal(size=m1)
    x2 = rng.normal(size=m2)
    return j1, j2, weights, x1, x2


def _second_level_sigma(a: np.ndarray, b: np.ndarray, damping: float) -> tuple[float, float, np.ndarray]:
    """``σ_min(A)``, ``σ_min(B Q)`` and ``Q = I - Aᵀ(AAᵀ + λ²I)⁻¹A`` in the ``W^½``-scaled space."""
    gram = a @ a.T + damping**2 * np.eye(a.shape[0])
    q = np.eye(a.shape[1]) - a.T @ np.linalg.solve(gram, a)
    return np.linalg.svd(a, compute_uv=False)[-1], np.linalg.svd(b @ q, compute_uv=False)[-1], q


@settings(max_examples=100, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 7), data=st.data())
def test_second_task_does_not_disturb_the_first(seed: int, n: int, data: st.DataObject) -> None:
    r"""(23): ``J₁v = ẋ₁`` whatever the second task; both met when jointly feasible.

    Without damping both hold to rounding. With damping ``λ`` the first task is
    missed by exactly ``λ²(AAᵀ+λ²)⁻¹(ẋ₁ + A Bᵀ M r)`` with ``A = J₁W^½``,
    ``B = J₂W^½``, ``Q = I - Aᵀ(AAᵀ+λ²)⁻¹A``, ``M = (BQ²Bᵀ+λ²)⁻¹``,
    ``r = ẋ₂ - J₂v₁`` (the second level leaks into the first through
    ``AQ = λ²(AAᵀ+λ²)⁻¹A``). Hence the bound checked below,

    .. math::
        \|J_1 v - ẋ_1\| \le \frac{λ^2}{σ_1^2 + λ^2}
        \Big(\|ẋ_1\| + \frac{\|A\|\,\|B\|\,\|r\|}{σ_2^2 + λ^2}\Big),
        \quad σ_1 = σ_{min}(A),\ σ_2 = σ_{min}(BQ).
    """
    m1 = data.draw(st.integers(1, n - 2))
    m2 = data.draw(st.integers(1, n - m1))
    j1, j2, weights, x1, x2 = _hierarchy_problem(seed, n, m1, m2)
    a, b = j1 * np.sqrt(weights), j2 * np.sqrt(weights)
    sigma1, sigma2, _ = _second_level_sigma(a, b, 0.0)
    if min(sigma1, sigma2) > 0.05:  # the undamped solve is well posed: both tasks met to rounding
        exact = prioritized_ivk([(j1, x1), (j2, x2)], weights, 0.0)
        scale = np.linalg.norm(j1, 2) * np.linalg.norm(exact) + np.linalg.norm(x1) + np.linalg.norm(x2)
        np.testing.assert_allclose(j1 @ exact, x1, atol=1e-10 * scale / sigma1)
        np.testing.assert_allclose(j2 @ exact, x2, atol=1e-10 * scale / min(sigma1, sigma2) ** 2)
        strong = prioritized_ivk([(j1, x1), (j2, 1e3 * x2)], weights, 0.0)  # cannot pull task 1 off
        np.testing.assert_allclose(j1 @ strong, x1, atol=1e-10 * 1e3 * scale / sigma1)
    damping = 1e-3
    sigma1, sigma2, _ = _second_level_sigma(a, b, damping)
    v1 = prioritized_ivk([(j1, x1)], weights, damping)
    r = np.linalg.norm(x2 - j2 @ v1)
    leak = np.linalg.norm(a, 2) * np.linalg.norm(b, 2) * r / (sigma2**2 + damping**2)
    bound = damping**2 / (sigma1**2 + damping**2) * (np.linalg.norm(x1) + leak)
    damped = prioritized_ivk([(j1, x1), (j2, x2)], weights, damping)
    assert np.linalg.norm(j1 @ damped - x1) <= (1 + 1e-6) * bound + 1e-12


def test_infeasible_second_task_is_met_in_least_squares_below_the_first() -> None:
    """Conflicting tasks: the first is met exactly, the second only where room is left."""
    j1 = np.array([[1.0, 0.0, 0.0]])
    j2 = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    v = prioritized_ivk([(j1, np.array([1.0])), (j2, np.array([-2.0, 0.5]))], np.ones(3), 0.0)
    np.testing.assert_allclose(v, [1.0, -3.0, 0.5], atol=1e-12)


# -- the filter: every row satisfied -----------------------------------------------------------


@settings(max_examples=40, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 7),
    dt=st.floats(1e-3, 0.1),
    displaced=st.sampled_from(DISPLACED),
    law=st.sampled_from(LAWS),
    with_secondary=st.booleans(),
    redundancy=st.sampled_from(REDUNDANCY),
)
def test_operational_request_satisfies_every_row(
    seed: int, n: int, dt: float, displaced: str, law: str, with_secondary: bool, redundancy: str
) -> None:
    """Closed loop, 16 random linear robots x 40 steps: command in the box, p in [0, 1]."""
    rng = np.random.default_rng(seed)
    batch, m = 16, int(rng.integers(1, min(n, 3) + 1))
    lim = random_limits(rng, n)
    filt = RccFilter(lim, dt, displaced=displaced, law=law, redundancy=redundancy)  # type: ignore[arg-type]
    jac = rng.normal(size=(batch, m, n))
    x0 = rng.normal(size=(batch, m))
    forward = linear_forward(x0, jac)
    q = rng.uniform(lim.q_min, lim.q_max, (batch, n))
    v_prev = np.zeros((batch, n))
    target = forward(q) + rng.normal(scale=2.0, size=(batch, m))
    j2 = rng.normal(size=(batch, 1, n))
    for k in range(40):
        if k % 10 == 0:  # a new, usually out-of-reach, target
            target = forward(q) + rng.normal(scale=2.0, size=(batch, m))
        secondary = (j2, rng.normal(size=(batch, 1))) if with_secondary else None
        res = filt.operational(q, v_prev, jac, target, forward, secondary=secondary)
        v = res.command
        assert np.all(np.isfinite(v))
        assert not res.fallback.any() and not res.incompatible.any()
        assert np.all((res.p >= 0.0) & (res.p <= 1.0))
        box = joint_box(q, v_prev, lim, dt)
        np.testing.assert_array_equal(res.lower, box[0])
        np.testing.assert_array_equal(res.upper, box[1])
        assert np.all(v >= res.lower - TOL) and np.all(v <= res.upper + TOL)
        assert np.all(res.v_b0 >= res.lower - TOL) and np.all(res.v_b0 <= res.upper + TOL)  # q_b in E_C
        np.testing.assert_allclose(v, res.v_b0 + res.p[..., None] * res.v_b, rtol=0, atol=1e-12)  # (19)
        assert np.all(res.v_b[res.passive_joints] == 0.0)  # passive joints frozen at q_b
        assert_within_limits(lim, dt, q, v_prev, v)
        q, v_prev = q + v * dt, v


def test_filter_makes_progress_toward_a_reachable_target() -> None:
    """Not only safe: with room to move the filter reaches the target (the checks above are not vacuous)."""
    rng = np.random.default_rng(3)
    lim = JointLimits.symmetric(np.full(3, 2.0), np.full(3, 1.0), np.full(3, 5.0))
    jac = rng.normal(size=(2, 3))
    forward = linear_forward(np.zeros(2), jac)
    for displaced in DISPLACED:
        filt = RccFilter(lim, 0.01, displaced=displaced)  # type: ignore[arg-type]
        q, v = np.zeros(3), np.zeros(3)
        target = forward(np.array([0.3, -0.2, 0.4]))
        for _ in range(300):
            res = filt.operational(q, v, jac, target, forward)
            v = res.command
            q = q + v * 0.01
        assert np.linalg.norm(forward(q) - target) < 0.05 * np.linalg.norm(target)


# -- joint-velocity requests -------------------------------------------------------------------


@settings(max_examples=60, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 7),
    dt=st.floats(1e-3, 0.1),
    displaced=st.sampled_from(DISPLACED),
)
def test_admissible_joint_velocity_comes_back_bit_identical(seed: int, n: int, dt: float, displaced: str) -> None:
    rng = np.random.default_rng(seed)
    lim = random_limits(rng, n)
    q, v_prev = reachable_state(rng, lim, dt, 32)
    filt = RccFilter(lim, dt, displaced=displaced)  # type: ignore[arg-type]
    lower, upper = joint_box(q, v_prev, lim, dt)
    u = rng.random(q.shape)
    u[0] = 0.0  # on the lower edge
    u[1] = 1.0  # on the upper edge
    v_des = np.clip(lower + u * (upper - lower), lower, upper)
    res = filt.joint_velocity(q, v_prev, v_des)
    assert np.array_equal(res.command, v_des)
    assert np.all(res.p == 1.0)
    assert res.command is not v_des  # a copy, the request is not aliased


@settings(max_examples=60, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 7),
    dt=st.floats(1e-3, 0.1),
    displaced=st.sampled_from(DISPLACED),
)
def test_inadmissible_joint_velocity_is_scaled_toward_it(seed: int, n: int, dt: float, displaced: str) -> None:
    """A request outside the box: the command is on the segment ``v_b0 -> v_des``, in the box."""
    rng = np.random.default_rng(seed)
    lim = random_limits(rng, n)
    q, v_prev = reachable_state(rng, lim, dt, 32)
    filt = RccFilter(lim, dt, displaced=displaced)  # type: ignore[arg-type]
    v_des = rng.normal(scale=5.0, size=q.shape)
    res = filt.joint_velocity(q, v_prev, v_des)
    assert np.all(res.command >= res.lower - TOL) and np.all(res.command <= res.upper + TOL)
    outside = np.any((v_des > res.upper) | (v_des < res.lower), axis=-1)
    assert np.all(res.p[outside] < 1.0)
    np.testing.assert_allclose(res.command, res.v_b0 + res.p[..., None] * (v_des - res.v_b0), atol=1e-12)
    assert_within_limits(lim, dt, q, v_prev, res.command)


def test_joint_velocity_rejects_a_wrong_shape() -> None:
    filt = RccFilter(JointLimits.symmetric([1.0, 1.0], 1.0, 1.0), 0.01)
    with pytest.raises(InvalidStateError):
        filt.joint_velocity(np.zeros(2), np.zeros(2), np.zeros(3))
    with pytest.raises(InvalidStateError):
        filt.joint_velocity(np.zeros(2), np.zeros(3), np.zeros(2))


# -- zero-width joint through the filter -------------------------------------------------------


def test_joint_with_zero_width_gets_no_share() -> None:
    """A joint at rest in a range narrower than ``A·dt²/8`` on both sides: ``U⁺`` gives [0, 0]."""
    dt = 0.01
    lim = JointLimits(
        q_min=np.array([-1.0, 0.0, -1.0]),
        q_max=np.array([1.0, 1e-6, 1.0]),
        v_min=np.full(3, -1.0),
        v_max=np.full(3, 1.0),
        a_min=np.full(3, -5.0),
        a_max=np.full(3, 5.0),
    )
    q = np.array([0.1, 5e-7, -0.2])
    v_prev = np.array([0.3, 0.0, -0.1])
    jac = np.array([[1.0, 2.0, 0.5], [0.0, 1.0, 1.0]])
    forward = linear_forward(np.zeros(2), jac)
    for displaced in DISPLACED:
        for law in LAWS:
            filt = RccFilter(lim, dt, displaced=displaced, law=law)  # type: ignore[arg-type]
            res = filt.operational(q, v_prev, jac, np.array([1.0, -1.0]), forward)
            assert res.lower[1] == res.upper[1] == 0.0
            assert res.v_b[1] == 0.0
            assert res.command[1] == 0.0
            assert np.all(res.v_b[[0, 2]] != 0.0)


# -- batch broadcasting -----------------------------------------------------------------------


@pytest.mark.parametrize("redundancy", REDUNDANCY)
@pytest.mark.parametrize("displaced", DISPLACED)
@pytest.mark.parametrize("law", LAWS)
def test_batch_equals_elementwise(displaced: str, law: str, redundancy: str) -> None:
    rng = np.random.default_rng(11)
    n, m, batch, dt = 4, 2, 8, 0.02
    lim = random_limits(rng, n)
    q, v_prev = reachable_state(rng, lim, dt, batch)
    jac = rng.normal(size=(batch, m, n))
    x0 = rng.normal(size=(batch, m))
    target = x0 + rng.normal(scale=2.0, size=(batch, m))
    p0 = rng.normal(size=(2, 3))
    jp = rng.normal(scale=0.3, size=(2, 3, n))
    normal = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    # Walls close enough for the stop test to fire on some robots; robot 0 is already inside one.
    start = plane_obstacles(q, p0, jp, normal, np.zeros((batch, 2)))
    gap = rng.uniform(0.0, 0.1, (batch, 2))
    gap[0, 0] = -0.01
    offset = gap - start.distance
    filt = RccFilter(lim, dt, displaced=displaced, law=law, ex_max=50.0, redundancy=redundancy)  # type: ignore[arg-type]
    whole = filt.operational(
        q, v_prev, jac, target, linear_forward(x0, jac), plane_obstacles(q, p0, jp, normal, offset)
    )
    v_des = rng.normal(size=q.shape)
    whole_joint = filt.joint_velocity(q, v_prev, v_des)
    for b in range(batch):
        one = filt.operational(
            q[b],
            v_prev[b],
            jac[b],
            target[b],
            linear_forward(x0[b], jac[b]),
            plane_obstacles(q[b], p0, jp, normal, offset[b]),
        )
        np.testing.assert_allclose(whole.command[b], one.command, rtol=1e-12, atol=1e-14)
        assert whole.p[b] == pytest.approx(float(one.p), rel=1e-12)
        np.testing.assert_array_equal(whole.passive_joints[b], one.passive_joints)
        np.testing.assert_array_equal(whole.triggered[b], one.triggered)
        assert bool(whole.fallback[b]) == bool(one.fallback)
        one_joint = filt.joint_velocity(q[b], v_prev[b], v_des[b])
        np.testing.assert_array_equal(whole_joint.command[b], one_joint.command)
    # The filter bound to a loop's arrays (FilterLoop) gives the same, state by state, over a closed loop
    # in which the arrays are updated in place, for both kinds of request.
    obstacles = plane_obstacles(q, p0, jp, normal, offset)
    q_l, v_l, jac_l, target_l, v_des_l = (np.ascontiguousarray(x, dtype=float) for x in (q, v_prev, jac, target, v_des))
    pairs = Obstacles(
        np.ascontiguousarray(obstacles.distance), np.ascontiguousarray(obstacles.normal),
        np.ascontiguousarray(obstacles.jacobian), np.array(obstacles.point), obstacles.positions_at,
    )  # fmt: skip
    forward = linear_forward(x0, jac)
    loop = filt.bind(q_l, v_l, jacobian=jac_l, target=target_l, forward=forward, obstacles=pairs)
    joint_loop = filt.bind(q_l, v_l, v_des=v_des_l)
    for step in range(5):
        walls = plane_obstacles(q_l, p0, jp, normal, offset)
        res = filt.operational(q_l.copy(), v_l.copy(), jac, target, forward, walls)
        res_joint = filt.joint_velocity(q_l.copy(), v_l.copy(), v_des)
        command = loop()
        np.testing.assert_array_equal(command, res.command)
        np.testing.assert_array_equal(loop.p, res.p)
        np.testing.assert_array_equal(loop.braking, res.braking.sum(-1))
        np.testing.assert_array_equal(loop.triggered, res.triggered.sum(-1))
        np.testing.assert_array_equal(loop.fallback, res.fallback)
        np.testing.assert_array_equal(loop.incompatible, res.incompatible)
        np.testing.assert_array_equal(joint_loop(), res_joint.command)
        assert joint_loop.command is not loop.command
        v_next = res.command.copy()
        q_l += v_next * filt.dt  # the loop's arrays, updated in place
        v_l[:] = v_next
        moved = plane_obstacles(q_l, p0, jp, normal, offset)
        pairs.distance[:], pairs.point[:] = moved.distance, moved.point
        if step == 0:
            assert res.triggered.any() and not res.fallback.all()  # the branches ran
    # The batch mixes the cases the loops of the filter branch on.
    assert whole.triggered.any() and not whole.triggered.all()
    assert not whole.fallback.all()  # robot 0 starts inside a wall: it may back out, no fallback needed
    if law == "passive":
        assert whole.passive_joints.any() or whole.passive_obstacles.any()


# -- obstacles ---------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 6),
    displaced=st.sampled_from(DISPLACED),
    law=st.sampled_from(LAWS),
    stop_test=st.sampled_from(("paper", "bound")),
    redundancy=st.sampled_from(REDUNDANCY),
    braking=st.sampled_from(BRAKING),
)
def test_obstacle_rows_are_satisfied_or_reported(
    seed: int, n: int, displaced: str, law: str, stop_test: str, redundancy: str, braking: str
) -> None:
    r"""Closed loop toward targets behind walls: ``J_A v <= d/dt`` (5) holds unless reported.

    With a linear robot the next distance is exactly ``d - J_A v dt``, so a met
    row means no penetration. A violated row must come with ``fallback`` and
    ``incompatible`` (never silent). The paper's test (16) is a heuristic and
    does let such events happen (always reported, checked here); the ``"bound"``
    test must avoid them all. For a linear robot ``‖J_p v‖ <= Σ_j ‖J_p[:, j]‖·|v_j|``,
    so the column norms of ``J_p`` play the role of the ``reach`` of each joint.
    """
    rng = np.random.default_rng(seed)
    dt, batch, pairs = 0.01, 8, 3
    lim = random_limits(rng, n)
    filt = RccFilter(lim, dt, displaced=displaced, law=law, stop_test=stop_test, redundancy=redundancy, braking=braking)  # type: ignore[arg-type]
    jac = rng.normal(scale=0.5, size=(batch, 3, n))  # task: a 3-D point
    x0 = rng.normal(size=(batch, 3))
    forward = linear_forward(x0, jac)
    p0 = rng.normal(size=(pairs, 3))
    jp = rng.normal(scale=0.5, size=(pairs, 3, n))
    normal = rng.normal(size=(pairs, 3))
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    reach = np.linalg.norm(jp, axis=1)  # (pairs, n)
    q = rng.uniform(lim.q_min, lim.q_max, (batch, n))
    start = plane_obstacles(q, p0, jp, normal, np.zeros((batch, pairs)))
    offset = -start.distance + rng.uniform(0.02, 0.3, (batch, pairs))  # each wall 2 to 30 cm away
    v_prev = np.zeros((batch, n))
    target = x0 + rng.normal(scale=3.0, size=(batch, 3))
    for _ in range(60):
        obs = dataclasses.replace(plane_obstacles(q, p0, jp, normal, offset), reach=reach)
        assert stop_test == "paper" or np.all(obs.distance >= 0.0)
        res = filt.operational(q, v_prev, jac, target, forward, obstacles=obs)
        v = res.command
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(res.p))
        rows = np.einsum("bmk,bmkn->bmn", obs.normal, obs.jacobian)
        row_velocity = np.einsum("bmn,bn->bm", rows, v)
        # rows (5): J_A v <= max(d, 0)/dt (a link inside its wall may back out, not go deeper)
        violated = np.any(row_velocity > np.maximum(obs.distance, 0.0) / dt + TOL, axis=-1)
        assert np.all(res.incompatible[violated])  # never silent
        assert np.all(res.fallback[violated])  # only the fallback may violate a row
        if stop_test == "bound":
            assert not res.fallback.any()
        fine = ~res.fallback
        assert np.all(v[fine] >= res.lower[fine] - TOL) and np.all(v[fine] <= res.upper[fine] + TOL)
        assert np.all(res.p >= 0.0) and np.all(res.p <= 1.0)
        assert_within_limits(lim, dt, q, v_prev, v)
        q, v_prev = q + v * dt, v


def _drive_into_wall(speed: float, offset: float, **filter_kwargs: object) -> tuple[float, float, int, int]:
    """One prismatic-like joint at full speed toward a wall ``offset`` [m] away.

    Returns (minimum distance [m], largest |acceleration| [rad/s²], steps in
    fallback, steps reported incompatible).
    """
    dt = 0.01
    lim = JointLimits.symmetric([5.0], [speed], [5.0])
    p0, jp, normal = np.zeros((1, 3)), np.array([[[1.0], [0.0], [0.0]]]), np.array([[1.0, 0.0, 0.0]])
    jac = np.array([[1.0]])
    forward = linear_forward(np.zeros(1), jac)
    filt = RccFilter(lim, dt, **filter_kwargs)  # type: ignore[arg-type]
    q, v_prev = np.zeros(1), np.zeros(1)
    min_distance, worst_acc, fallbacks, reported = np.inf, 0.0, 0, 0
    for _ in range(300):
        obs = dataclasses.replace(plane_obstacles(q, p0, jp, normal, np.array([offset])), reach=np.ones((1, 1)))
        res = filt.operational(q, v_prev, jac, np.array([offset + 2.0]), forward, obstacles=obs)
        worst_acc = max(worst_acc, float(np.abs(res.command - v_prev)[0] / dt))
        fallbacks += int(res.fallback)
        reported += int(res.incompatible)
        q, v_prev = q + res.command * dt, res.command
        min_distance = min(min_distance, offset - float(q[0]))
    return min_distance, worst_acc, fallbacks, reported


def test_obstacle_braking_has_an_effect() -> None:
    """Toward a wall at 0.8 m/s: with (16)-(17) the joint stops in time; without, (8) breaks.

    ``scheme="algorithm1"`` keeps the row (5) but has no stop test: near the wall
    the only admissible command is an impossible deceleration.
    """
    min_distance, worst_acc, fallbacks, reported = _drive_into_wall(0.8, 1.0)
    assert 0.0 <= min_distance < 0.02  # close to the wall: the row mattered
    assert worst_acc <= 5.0 + TOL / 0.01
    assert fallbacks == reported == 0
    _, worst_acc, _, reported = _drive_into_wall(0.8, 1.0, scheme="algorithm1")
    assert worst_acc > 5 * 5.0 and reported > 0


@pytest.mark.parametrize("offset", [1.0, 1.003])
def test_paper_stop_test_is_only_a_heuristic(offset: float) -> None:
    r"""Found while writing these tests: (16) with ``e = 1 cm`` is late when ``|J_A v|·dt > e``.

    At 1.5 m/s the gap ``d - d_stop`` shrinks by 1.5 cm per step, so it can jump
    from above ``e`` to below 0 between two iterations and braking starts too
    late: the joint enters the wall by ~2 mm. The filter reports every such step
    (fallback to ``v_dec``, ``incompatible``). The ``"bound"`` stop test does not
    let it happen.
    """
    min_distance, worst_acc, fallbacks, reported = _drive_into_wall(1.5, offset, stop_test="paper")
    assert min_distance < 0.0
    assert fallbacks > 0 and reported > 0
    assert worst_acc <= 5.0 + TOL / 0.01  # still within the acceleration limits
    min_distance, worst_acc, fallbacks, reported = _drive_into_wall(1.5, offset, stop_test="bound")
    assert min_distance >= 0.0 and fallbacks == reported == 0


def _one_wall(v_prev: np.ndarray, distance: float, jp_row: tuple[float, ...]):
    """Two joints, one point, a wall along +x at ``distance`` [m]; ``J_p`` rows (3, 2)."""
    lim = JointLimits.symmetric(np.full(2, 2.0), np.full(2, 1.5), np.full(2, 5.0))
    jp = np.zeros((1, 3, 2))
    jp[0, 0, :] = jp_row
    normal = np.array([[1.0, 0.0, 0.0]])
    p0 = np.zeros((1, 3))
    q = np.zeros(2)
    obs = plane_obstacles(q, p0, jp, normal, np.array([distance]))
    return lim, q, obs


def test_stop_test_triggers_braking() -> None:
    """(16)-(17): within ``e + d_stop`` of the wall, joints that move the point brake at full rate."""
    dt = 0.01
    v_prev = np.array([1.0, 0.8])
    lim, q, obs = _one_wall(v_prev, 0.1, (1.0, 0.0))  # joint 1 moves parallel to the wall
    d_stop = braking_displacement(v_prev, lim, dt)[0]  # ≈ 0.095 m toward the wall
    assert 0.1 - d_stop < 0.01  # the test (16) must fire
    jac = np.array([[1.0, 0.0], [0.0, 1.0]])
    forward = linear_forward(np.zeros(2), jac)
    v_dec = max_deceleration_velocity(v_prev, lim, dt)
    for displaced in DISPLACED:
        filt = RccFilter(lim, dt, displaced=displaced, envelope=0.01)  # type: ignore[arg-type]
        res = filt.operational(q, v_prev, jac, np.array([5.0, 5.0]), forward, obstacles=obs)
        assert res.triggered[0]
        np.testing.assert_array_equal(res.braking, [True, False])
        assert res.upper[0] == v_dec[0]  # σ v <= σ v_dec with σ = +1
        assert res.command[0] <= v_dec[0] + TOL
        assert res.command[1] > v_dec[1]  # the other joint is free to accelerate
        # Far from the wall nothing fires.
        _, _, far = _one_wall(v_prev, 1.0, (1.0, 0.0))
        res_far = filt.operational(q, v_prev, jac, np.array([5.0, 5.0]), forward, obstacles=far)
        assert not res_far.triggered.any() and not res_far.braking.any()
        assert res_far.command[0] > v_dec[0]


def test_joint_at_rest_stays_at_rest_when_braking() -> None:
    dt = 0.01
    v_prev = np.array([0.0, 1.0])
    lim, q, obs = _one_wall(v_prev, 0.005, (1.0, 1.0))  # within the envelope
    jac = np.eye(2)
    filt = RccFilter(lim, dt)
    res = filt.operational(q, v_prev, jac, np.array([5.0, 5.0]), linear_forward(np.zeros(2), jac), obstacles=obs)
    assert res.triggered[0]
    assert res.braking.all()
    assert res.lower[0] == res.upper[0] == 0.0
    assert res.command[0] == 0.0
    assert res.command[1] <= max_deceleration_velocity(v_prev, lim, dt)[1] + TOL


@pytest.mark.parametrize("displaced", DISPLACED)
@pytest.mark.parametrize(("v0", "distance"), [(1.5, 0.005)], ids=["too-fast"])
def test_fallback_when_a_row_is_negative_at_q_b(displaced: str, v0: float, distance: float) -> None:
    """``L_b < 0`` at ``q_b``: the command is ``v_dec``, finite, and the violation is reported."""
    dt = 0.01
    v_prev = np.array([v0, 0.0])
    lim, q, obs = _one_wall(v_prev, distance, (1.0, 0.0))
    jac = np.eye(2)
    filt = RccFilter(lim, dt, displaced=displaced)  # type: ignore[arg-type]
    res = filt.operational(q, v_prev, jac, np.array([5.0, 0.0]), linear_forward(np.zeros(2), jac), obstacles=obs)
    v_dec = max_deceleration_velocity(v_prev, lim, dt)
    assert res.fallback
    np.testing.assert_array_equal(res.command, v_dec)
    assert np.all(np.isfinite(res.command))
    assert res.incompatible  # v_dec still crosses the row: reported, not hidden
    joint = filt.joint_velocity(q, v_prev, np.array([1.0, 1.0]), obstacles=obs)
    assert joint.fallback
    np.testing.assert_array_equal(joint.command, v_dec)


@pytest.mark.parametrize("displaced", DISPLACED)
def test_penetrating_link_may_back_out_but_not_go_deeper(displaced: str) -> None:
    """A link inside its wall (a state set from outside): ``J_A v <= 0``, no braking, no fallback."""
    dt = 0.01
    v_prev = np.zeros(2)
    lim, q, obs = _one_wall(v_prev, -0.01, (1.0, 0.0))
    jac = np.eye(2)
    filt = RccFilter(lim, dt, displaced=displaced)  # type: ignore[arg-type]
    forward = linear_forward(np.zeros(2), jac)
    deeper = filt.operational(q, v_prev, jac, np.array([5.0, 0.0]), forward, obstacles=obs)
    rows = np.einsum("...mk,...mkn->...mn", obs.normal, obs.jacobian)
    assert not deeper.fallback and not deeper.triggered.any()
    assert deeper.incompatible  # being inside the wall is reported
    assert np.all(rows @ deeper.command <= TOL)
    out = filt.operational(q, v_prev, jac, np.array([-5.0, 0.0]), forward, obstacles=obs)
    assert np.all(rows @ out.command < 0.0)  # backs out of the wall


# -- configuration errors ----------------------------------------------------------------------


LIM2 = JointLimits.symmetric([1.0, 1.0], 1.0, 1.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dt": 0.0},
        {"dt": -0.01},
        {"dt": float("nan")},
        {"dt": float("inf")},
        {"dt": "fast"},
        {"scheme": "algorithm3"},
        {"displaced": "middle"},
        {"law": "qp"},
        {"variant": "U-"},
        {"position_form": "tight"},
        {"stop_test": "guess"},
        {"h": 0.0},
        {"ex_max": -1.0},
        {"damping": -1e-3},
        {"envelope": -0.01},
    ],
    ids=lambda kw: "-".join(f"{k}={v}" for k, v in kw.items()),
)
def test_bad_configuration_raises(kwargs: dict[str, object]) -> None:
    args = {"dt": 0.01} | kwargs
    dt = args.pop("dt")
    name = next(iter(kwargs))
    with pytest.raises(InvalidConfigError, match=name):
        RccFilter(LIM2, dt, **args)  # type: ignore[arg-type]


def test_limits_must_be_joint_limits() -> None:
    with pytest.raises(InvalidConfigError, match="JointLimits"):
        RccFilter({"q_min": [-1.0]}, 0.01)  # type: ignore[arg-type]


def test_valid_configuration_defaults() -> None:
    filt = RccFilter(LIM2, 0.01)
    assert (filt.scheme, filt.displaced, filt.law, filt.variant) == ("displaced", "centre", "hierarchy", "U+")
    assert filt.position_form == "compatible"
    assert RccFilter(LIM2, 0.01, scheme="algorithm1").position_form == "intuitive"


def test_bind_checks_its_arrays_once_with_clear_errors() -> None:
    """bind() refuses what a loop could not update in place, naming the array and the shape it needs."""
    lim = JointLimits.symmetric(position=[1.0] * 3, velocity=1.0, acceleration=5.0)
    filt = RccFilter(lim, 0.01)
    q, v = np.zeros((2, 3)), np.zeros((2, 3))
    jac, target = np.zeros((2, 2, 3)), np.zeros((2, 2))

    def forward(q_b: np.ndarray) -> np.ndarray:
        return q_b[:, :2]

    with pytest.raises(InvalidStateError, match=r"q must be a C-contiguous float64 array of shape \(B, 3\)"):
        filt.bind(np.zeros((2, 4)), v, v_des=v.copy())
    with pytest.raises(InvalidStateError, match="v_prev"):
        filt.bind(q, np.zeros((2, 3), dtype=np.float32), v_des=v.copy())
    with pytest.raises(InvalidStateError, match="v_des"):
        filt.bind(q, v, v_des=np.zeros((6, 3))[::2])  # a strided view: not updated where the loop reads
    with pytest.raises(InvalidStateError, match="target"):
        filt.bind(q, v, jacobian=jac, target=np.zeros((2, 3)), forward=forward)
    with pytest.raises(InvalidConfigError, match="forward"):
        filt.bind(q, v, jacobian=jac, target=target)
    with pytest.raises(InvalidConfigError, match="not both"):
        filt.bind(q, v, jacobian=jac, target=target, forward=forward, v_des=v.copy())
    with pytest.raises(InvalidConfigError, match="jacobian, target and forward"):
        filt.bind(q, v)
    loop = filt.bind(q, v, jacobian=jac, target=target, forward=forward)
    target[:] = [[0.5, 0.0], [0.0, -0.5]]  # written in place after binding: the next call sees it
    jac[:] = np.eye(2, 3)
    command = loop()
    assert command.shape == (2, 3) and np.all(np.sign(command[:, :2]) == np.sign(target))
    assert loop.p.shape == loop.braking.shape == loop.fallback.shape == (2,) and np.all(loop.p > 0.0)

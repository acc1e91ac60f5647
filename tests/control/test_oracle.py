r"""The filter against independent references: a QP solver and hand-written NumPy formulas.

The package has one implementation of each equation (compiled with numba).
These tests hold it to an oracle written here, from the paper, in plain
NumPy (LU solves where the package uses Cholesky: commands agree to rounding,
which the damped systems amplify by up to ~1/λ²), and to a QP solved by
daqp on the same rows: when the QP finds the request itself admissible, the
filter returns it unchanged; and the returned command meets every row the
QP was given unless the filter reports why not.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import qpsolvers
from hypothesis import given, settings
from hypothesis import strategies as st

from rcc_gym.control import BOX_TOLERANCE, JointLimits, Obstacles, RccFilter, saturated_velocity
from rcc_gym.control.displaced import SELF_MOTION_DAMPING
from rcc_gym.envs import make_env
from tests.control.test_ivk_and_filter import (
    DISPLACED,
    LAWS,
    linear_forward,
    plane_obstacles,
    random_limits,
    reachable_state,
)

TOL = BOX_TOLERANCE
DISCRETE = ("passive_joints", "passive_obstacles", "active_joints", "active_obstacles", "fallback", "incompatible")

# -- the oracle: the paper's equations in plain NumPy, one state at a time ------------------------------


def u_bound(d: np.ndarray, a: np.ndarray, dt: float, plus: bool = True) -> np.ndarray:
    """(10), (33)."""
    d = np.maximum(d, 0.0)
    s = np.sqrt(2.0 * a * d) / (a * dt)
    u = (d + 0.5 * (s * s - s) * a * dt * dt) / ((s + 1.0) * dt)
    return np.maximum(u, 0.0) if plus else u


def oracle_box(lim: JointLimits, dt: float, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(7), (8), (9) [corrected]/(33) and v_dec (12)-(13)."""
    lower = np.max([lim.v_min, v + lim.a_min * dt, -u_bound(q - lim.q_min, lim.a_max, dt)], axis=0)
    upper = np.min([lim.v_max, v + lim.a_max * dt, u_bound(lim.q_max - q, -lim.a_min, dt)], axis=0)
    v_dec = np.where(v > 0, np.maximum(v + lim.a_min * dt, 0), np.minimum(v + lim.a_max * dt, 0))
    return lower, upper, v_dec


def oracle_brake_travel(lim: JointLimits, dt: float, v: np.ndarray) -> np.ndarray:
    """Displacement of a full brake, summed step by step (not the closed form)."""
    travel = np.zeros_like(v)
    for i, vi in enumerate(v):
        while vi != 0.0:
            vi = max(vi + lim.a_min[i] * dt, 0.0) if vi > 0 else min(vi + lim.a_max[i] * dt, 0.0)
            travel[i] += vi * dt
    return travel


def oracle_constraints(filt: RccFilter, q: np.ndarray, v: np.ndarray, obs: Obstacles | None):
    """Step 1 of Algorithm 2 for one state: box after braking, rows (5), triggered (16), braking (17)."""
    lim, dt = filt.limits, filt.dt
    lower, upper, v_dec = oracle_box(lim, dt, q, v)
    if obs is None:
        return lower, upper, v_dec, np.zeros((0, q.size)), np.zeros(0), np.zeros(0, bool), np.zeros(q.size, bool)
    rows = np.einsum("mk,mkn->mn", obs.normal, obs.jacobian)
    limits = np.maximum(obs.distance, 0.0) / dt
    if filt.stop_test == "paper":
        d_stop = np.einsum("mk,mk->m", obs.normal, obs.positions_at(q + oracle_brake_travel(lim, dt, v)) - obs.point)
        moves = np.abs(rows) > 1e-9
    else:
        ends = np.stack([lower, upper])
        theta = np.max(np.abs(ends) * dt + np.abs([oracle_brake_travel(lim, dt, e) for e in ends]), axis=0)
        d_stop, moves = obs.reach @ theta, obs.reach > 0
    triggered = (obs.distance - d_stop < filt.envelope) & (obs.distance >= 0)
    braking = (triggered[:, None] & moves).any(axis=0)
    if filt.stop_test == "bound":
        lower, upper = np.where(braking, v_dec, lower), np.where(braking, v_dec, upper)
    else:
        upper = np.where(braking & (v >= 0), np.minimum(upper, v_dec), upper)
        lower = np.where(braking & (v <= 0), np.maximum(lower, v_dec), lower)
    return lower, upper, v_dec, rows, limits, triggered, braking


def oracle_saturated(error: np.ndarray, h: float, dt: float) -> np.ndarray:
    """(22) [corrected]."""
    norm = np.linalg.norm(error)
    return np.zeros_like(error) if norm == 0 else error / norm * min(h, norm / dt)


def oracle_pinv(jac: np.ndarray, w: np.ndarray, damping: float) -> np.ndarray:
    """``W Jᵀ (J W Jᵀ + λ²I)⁻¹`` by LU."""
    jw = jac * w
    return jw.T @ np.linalg.inv(jw @ jac.T + damping**2 * np.eye(jac.shape[0]))


def oracle_ivk(levels: list[tuple[np.ndarray, np.ndarray]], w: np.ndarray, damping: float, z: np.ndarray | None):
    """(23) [corrected], for any number of levels, then ``z`` in the null space of all of them."""
    n = w.size
    v, proj = np.zeros(n), np.eye(n)
    levels = [(j, x) for j, x in levels if j.shape[0]]
    for jac, xdot in levels:
        pinv = oracle_pinv(jac @ proj, w, damping)
        v = v + pinv @ (xdot - jac @ v)
        proj = proj - pinv @ jac @ proj
    if z is not None and levels:
        stacked = np.concatenate([j for j, _ in levels])
        v = v + w * z - oracle_pinv(stacked, w, damping) @ (stacked @ (w * z))
    return v


def oracle_exceedances(v_b, v_b0, lower, upper, rows, limits):
    """Rooms (25) and each row's exceedance ``(J_C v_b)_i / L_b,i``: box rows (n,), obstacle rows (m,)."""
    up, down, room = upper - v_b0, lower - v_b0, limits - rows @ v_b0
    box = np.zeros_like(v_b)
    for i, vi in enumerate(v_b):
        r = up[i] if vi > 0 else down[i]
        box[i] = 0.0 if vi == 0 else (vi / r if r * vi > 0 else np.inf)
    rv = rows @ v_b
    obstacle = np.where(rv <= 0, 0.0, np.divide(rv, room, out=np.full_like(rv, np.inf), where=room > 0))
    return box, obstacle, room


def oracle_damped_centre(lower, upper, v_prev, jac, lim, dt, damping):  # noqa: ANN001, ANN201
    """``v_b0`` of ``displaced="damped_centre"`` as its docstring writes it, by LU, for one state."""
    width = np.maximum(upper - lower, 0.0)
    w = width / width.max() if width.max() > 0 else np.zeros_like(width)
    u = np.where(w > 0, v_prev, 0.0)
    z = u - oracle_pinv(jac, w, damping) @ (jac @ u)
    room = np.where(z > 0, -lim.a_min, lim.a_max) * dt
    ratio = np.min(np.where(z != 0, room / np.where(z != 0, np.abs(z), 1.0), np.inf))
    kappa = min(1.0, SELF_MOTION_DAMPING * ratio)
    return np.minimum(np.maximum(0.5 * (lower + upper) - kappa * z, lower + width / 4), upper - width / 4)


def oracle_law(filt: RccFilter, q, v, jac, target, forward, obs, null=None, secondary=None):
    """Algorithm 2 for one state, with passive avoidance and the fallback, in NumPy. Returns a dict."""
    lower, upper, v_dec, rows, limits, triggered, braking = oracle_constraints(filt, q, v, obs)
    n, m = q.size, rows.shape[0]
    if filt.scheme == "algorithm1":
        v_b0 = np.zeros(n)
    elif filt.displaced == "centre":
        v_b0 = 0.5 * (lower + upper)
    elif filt.displaced == "max_deceleration":
        v_b0 = np.clip(v_dec, lower, upper)
    else:
        v_b0 = oracle_damped_centre(lower, upper, v, jac, filt.limits, filt.dt, filt.damping)
    width = np.maximum(upper - lower, 0.0)
    w = width / width.max() if width.max() > 0 else np.zeros(n)
    xdot = oracle_saturated(target - forward(q + v_b0 * filt.dt), filt.h, filt.dt)
    tasks = [(jac, xdot)]
    if secondary is not None:
        tasks.append((secondary[0], secondary[1] - secondary[0] @ v_b0))
    z = None if null is None else null - v_b0
    passive_j, passive_o = np.zeros(n, bool), np.zeros(m, bool)
    v_b = oracle_ivk(tasks, w, filt.damping, z)
    ex_box, ex_obs, room = oracle_exceedances(v_b, v_b0, lower, upper, rows, limits)
    iterations = 1
    if filt.law == "passive" and filt.scheme == "displaced":
        while iterations <= n + m:
            ex = np.concatenate([np.where(passive_j, 0.0, ex_box), np.where(passive_o, 0.0, ex_obs)])
            if not ex.max() > filt.ex_max:
                break
            worst = int(ex.argmax())
            if worst < n:
                passive_j[worst] = True
            else:
                passive_o[worst - n] = True
            iterations += 1
            level = [(rows[passive_o], np.zeros(int(passive_o.sum())))]
            v_b = oracle_ivk(level + tasks, np.where(passive_j, 0.0, w), filt.damping, z)
            ex_box, ex_obs, room = oracle_exceedances(v_b, v_b0, lower, upper, rows, limits)
    p = 1.0 / max(1.0, ex_box.max(initial=0.0), ex_obs.max(initial=0.0))  # (26) [corrected]
    command = v_b0 + p * v_b  # (19)
    fallback = filt.scheme == "displaced" and (bool((lower > upper + TOL).any()) or bool((room < -TOL).any()))
    if fallback:
        command = v_dec
    return {
        "command": command, "lower": lower, "upper": upper, "v_b0": v_b0, "v_b": v_b, "p": p, "braking": braking,
        "triggered": triggered, "passive_joints": passive_j, "passive_obstacles": passive_o, "fallback": fallback,
        "iterations": iterations, "rows": rows, "row_limits": limits,
    }  # fmt: skip


def assert_matches_oracle(res, want: dict, b=(), atol: float = 1e-7) -> None:
    for name in ("command", "v_b", "v_b0", "lower", "upper", "p"):
        got = np.asarray(getattr(res, name))[b]
        np.testing.assert_allclose(got, want[name], rtol=1e-7, atol=atol, err_msg=name)
    for name in ("braking", "triggered", "passive_joints", "passive_obstacles", "fallback"):
        np.testing.assert_array_equal(np.asarray(getattr(res, name))[b], want[name], err_msg=name)


def assert_every_row(res, rows: np.ndarray, row_limits: np.ndarray, b=()) -> None:
    """The command meets its box and every obstacle row, or says that it does not (never silent)."""
    v = np.asarray(res.command)[b]
    lower, upper = np.asarray(res.lower)[b], np.asarray(res.upper)[b]
    broken = bool(np.any(v > upper + TOL) or np.any(v < lower - TOL) or np.any(rows @ v > row_limits + TOL))
    if broken:
        assert np.asarray(res.incompatible)[b] and np.asarray(res.fallback)[b]
    p = float(np.asarray(res.p)[b])
    assert 0.0 <= p <= 1.0


# -- random problems ---------------------------------------------------------------------------------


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
    return rng, lim, dt, q, v_prev, jac, target, x0, obstacles


def _one(obstacles: Obstacles | None, b: int) -> Obstacles | None:
    if obstacles is None:
        return None
    positions_at = obstacles.positions_at
    return dataclasses.replace(
        obstacles,
        distance=obstacles.distance[b],
        normal=obstacles.normal[b],
        jacobian=obstacles.jacobian[b],
        point=obstacles.point[b],
        positions_at=positions_at,
    )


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
def test_operational_matches_the_oracle(
    seed: int, n: int, m: int, displaced: str, law: str, stop_test: str, with_obstacles: bool, with_null: bool
) -> None:
    """Every output of a batch call against the NumPy oracle; one state alone equals its batch element bit for bit."""
    rng, lim, dt, q, v_prev, jac, target, x0, obstacles = _problem(seed, n, m, batch=6, pairs=3)
    obstacles = obstacles if with_obstacles else None
    null = rng.normal(size=q.shape) if with_null else None
    filt = RccFilter(lim, dt, displaced=displaced, law=law, stop_test=stop_test, ex_max=20.0)  # type: ignore[arg-type]
    forward = linear_forward(x0, jac)
    whole = filt.operational(q, v_prev, jac, target, forward, obstacles, null_velocity=null)
    for b in range(q.shape[0]):
        one_obs = _one(obstacles, b)
        fwd = linear_forward(x0[b], jac[b])
        nb = None if null is None else null[b]
        want = oracle_law(filt, q[b], v_prev[b], jac[b], target[b], fwd, one_obs, null=nb)
        assert_matches_oracle(whole, want, b)
        assert whole.iterations >= want["iterations"]
        assert_every_row(whole, want["rows"], want["row_limits"], b)
        np.testing.assert_array_equal(whole.v_b[b][whole.passive_joints[b]], 0.0)  # frozen at q_b
        one = filt.operational(q[b], v_prev[b], jac[b], target[b], fwd, one_obs, null_velocity=nb)
        np.testing.assert_array_equal(one.command, whole.command[b])
        assert float(one.p) == float(whole.p[b])
        for name in DISCRETE:
            np.testing.assert_array_equal(getattr(one, name), getattr(whole, name)[b], err_msg=name)


def test_the_wall_scene_matches_the_oracle() -> None:
    """Random operator at the wall (the paper's IV-B filter): passive iterations happen; the oracle agrees."""
    env = make_env("7r_wall", "rcc")
    arm = env.unwrapped
    kin = arm.kinematics
    f = env.filter
    kw = {k: getattr(f, k) for k in ("scheme", "law", "h", "damping", "ex_max", "variant", "envelope", "stop_test")}
    filt = RccFilter(f.limits, f.dt, displaced="max_deceleration", **kw)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    iterations = []
    for _ in range(300):
        action = rng.uniform(-1.0, 1.0, 3)
        obstacles, jac = arm.obstacle_pairs(), kin.ee_jacobian(arm.data)
        target = env.desired_target(arm.check_action(action))
        null = rng.uniform(-1.0, 1.0, arm.n)  # through the passive iterations too
        res = filt.operational(arm.q, arm.v, jac, target, kin.forward, obstacles, null_velocity=null)
        want = oracle_law(filt, arm.q, arm.v, jac, target, kin.forward, obstacles, null=null)
        assert_matches_oracle(res, want)
        assert res.iterations == want["iterations"]
        assert_every_row(res, want["rows"], want["row_limits"])
        iterations.append(res.iterations)
        env.step(action)
    assert max(iterations) > 2 and np.mean(np.array(iterations) > 1) > 0.1


@pytest.mark.parametrize("scheme", ["displaced", "algorithm1"])
def test_secondary_task_and_joint_velocity_match_the_oracle(scheme: str) -> None:
    rng, lim, dt, q, v_prev, jac, target, x0, obstacles = _problem(3, 5, 2, batch=8, pairs=2)
    j2 = rng.normal(size=(8, 2, 5))
    x2 = rng.normal(size=(8, 2))
    filt = RccFilter(lim, dt, scheme=scheme)  # type: ignore[arg-type]
    res = filt.operational(q, v_prev, jac, target, linear_forward(x0, jac), obstacles, (j2, x2))
    v_des = rng.normal(scale=2.0, size=q.shape)
    joint = filt.joint_velocity(q, v_prev, v_des, obstacles)
    for b in range(8):
        fwd = linear_forward(x0[b], jac[b])
        want = oracle_law(filt, q[b], v_prev[b], jac[b], target[b], fwd, _one(obstacles, b), secondary=(j2[b], x2[b]))
        if scheme == "algorithm1":  # the intuitive position form (6)
            continue
        assert_matches_oracle(res, want, b)
        # joint velocity: the task J = I, v_b = v_des - v_b0, p by (25)-(26), command (19)
        v_b = v_des[b] - want["v_b0"]
        ex_box, ex_obs, _ = oracle_exceedances(
            v_b, want["v_b0"], want["lower"], want["upper"], want["rows"], want["row_limits"]
        )
        p = 1.0 / max(1.0, ex_box.max(), ex_obs.max(initial=0.0))
        assert float(joint.p[b]) == pytest.approx(p, rel=1e-12)
        if not joint.fallback[b]:
            expect = v_des[b] if p == 1.0 else want["v_b0"] + p * v_b
            np.testing.assert_allclose(joint.command[b], expect, rtol=0, atol=1e-12)
    exact = (joint.p == 1.0) & ~joint.fallback
    np.testing.assert_array_equal(joint.command[exact], v_des[exact])  # admissible requests come back as they are


def test_saturated_velocity_is_22() -> None:
    rng = np.random.default_rng(2)
    errors = rng.normal(scale=0.2, size=(50, 3)) * rng.uniform(0.0, 1.0, (50, 1)) ** 4
    errors[0] = 0.0
    got = saturated_velocity(errors, 10.0, 0.01)
    want = np.array([oracle_saturated(e, 10.0, 0.01) for e in errors])
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)
    speed = np.linalg.norm(got, axis=-1)
    assert np.all(speed <= 10.0 * (1 + 1e-14)) and speed[0] == 0.0
    assert np.any(speed < 10.0 * (1 - 1e-6)) and np.any(np.isclose(speed, 10.0))  # both branches of the min


# -- the QP oracle -----------------------------------------------------------------------------------


def _qp_projection(lower, upper, rows, row_limits, v_des) -> np.ndarray | None:
    """``argmin ‖v - v_des‖²`` subject to the box and ``rows·v <= row_limits``, by daqp (None: infeasible)."""
    n = v_des.size
    g = rows if rows.size else None
    h = row_limits if rows.size else None
    return qpsolvers.solve_qp(np.eye(n), -v_des, g, h, lb=lower, ub=np.maximum(upper, lower), solver="daqp")


@settings(max_examples=40, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 7),
    displaced=st.sampled_from(DISPLACED),
    stop_test=st.sampled_from(("paper", "bound")),
    scale=st.sampled_from((0.02, 0.3, 3.0)),
)
def test_joint_velocity_against_the_qp(seed: int, n: int, displaced: str, stop_test: str, scale: float) -> None:
    """Requests near and far from the box, the QP on the same rows as the judge.

    Where the QP's projection of ``v_des`` is ``v_des`` itself (admissible),
    the filter returns it bit for bit with ``p = 1``. Otherwise its command is
    feasible for the QP's rows, on the segment from ``v_b0`` to ``v_des``, with
    ``p < 1`` — unless it reports a fallback, which only happens where the
    QP's rows (shifted to ``q_b``) leave ``q_b`` outside an obstacle row.
    """
    rng, lim, dt, q, v_prev, _, _, _, obstacles = _problem(seed, n, 1, batch=12, pairs=2)
    filt = RccFilter(lim, dt, displaced=displaced, stop_test=stop_test)  # type: ignore[arg-type]
    c = filt.constraints(q, v_prev, obstacles)
    v_des = c.lower + rng.uniform(-1.0, 2.0, q.shape) * (c.upper - c.lower) + rng.normal(scale=scale, size=q.shape)
    v_b0 = filt.joint_velocity(q, v_prev, v_des, obstacles).v_b0
    v_des[::4] = v_b0[::4]  # q_b itself: admissible wherever the rows are met at q_b
    v_des[2::4] = v_b0[2::4] + 0.01 * (v_des[2::4] - v_b0[2::4])  # a short step from q_b
    res = filt.joint_velocity(q, v_prev, v_des, obstacles)
    inside = (v_des >= c.lower) & (v_des <= c.upper)
    meets = inside.all(axis=-1) & np.all(np.einsum("bmn,bn->bm", c.rows, v_des) <= c.row_limits, axis=-1)
    admitted = 0
    for b in range(q.shape[0]):
        rows, row_limits = c.rows[b], c.row_limits[b]
        qp = _qp_projection(c.lower[b], c.upper[b], rows, row_limits, v_des[b])
        v = res.command[b]
        if qp is not None and np.allclose(qp, v_des[b], rtol=0, atol=1e-12):  # admissible
            admitted += 1
            np.testing.assert_array_equal(v, v_des[b])
            assert res.p[b] == 1.0 and not res.fallback[b]
            continue
        assert_every_row(res, rows, row_limits, b)
        if res.fallback[b]:
            assert np.any(row_limits - rows @ res.v_b0[b] < -TOL) or np.any(c.lower[b] > c.upper[b] + TOL)
            continue
        assert qp is not None  # the filter's command is feasible, so the QP is too
        assert res.p[b] < 1.0 or np.allclose(v, v_des[b], rtol=0, atol=1e-9)  # outside: scaled toward it
        np.testing.assert_allclose(v, res.v_b0[b] + res.p[b] * (v_des[b] - res.v_b0[b]), atol=1e-12)
        assert np.linalg.norm(v - v_des[b]) >= np.linalg.norm(qp - v_des[b]) - 1e-9  # the QP is the closest point
    assert admitted == int(meets.sum())  # the QP and the rows agree
    assert admitted > 0 or res.fallback[::4].all()  # the branch ran


@settings(max_examples=25, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 7),
    displaced=st.sampled_from(DISPLACED),
    law=st.sampled_from(LAWS),
    redundancy=st.sampled_from(("scaling", "sns", "lsq")),
    braking=st.sampled_from(("pin", "graded")),
)
def test_operational_request_is_feasible_for_the_qp(
    seed: int, n: int, displaced: str, law: str, redundancy: str, braking: str
) -> None:
    """The filter's command is a feasible point of the QP's rows whenever it reports no fallback."""
    rng, lim, dt, q, v_prev, jac, target, x0, obstacles = _problem(seed, n, 2, batch=8, pairs=3)
    filt = RccFilter(lim, dt, displaced=displaced, law=law, stop_test="bound", redundancy=redundancy, braking=braking)  # type: ignore[arg-type]
    res = filt.operational(q, v_prev, jac, target, linear_forward(x0, jac), obstacles)
    c = filt.constraints(q, v_prev, obstacles)
    np.testing.assert_array_equal(res.lower, c.lower)
    np.testing.assert_array_equal(res.upper, c.upper)
    for b in np.flatnonzero(~res.fallback):
        v = res.command[b]
        assert np.all(v >= c.lower[b] - TOL) and np.all(v <= c.upper[b] + TOL)
        assert np.all(c.rows[b] @ v <= c.row_limits[b] + TOL) or c.inside[b].any()
        if not c.inside[b].any():  # a QP started from the command agrees it is feasible (it moves it by nothing)
            qp = _qp_projection(c.lower[b], c.upper[b], c.rows[b], c.row_limits[b], v)
            assert qp is not None
            np.testing.assert_allclose(qp, v, atol=1e-8)
        assert 0.0 <= res.p[b] <= 1.0


# -- step 1 alone, shapes and singularities -------------------------------------------------------------


@pytest.mark.parametrize("stop_test", ["paper", "bound"])
@pytest.mark.parametrize("scheme", ["displaced", "algorithm1"])
def test_constraints_match_the_oracle(stop_test: str, scheme: str) -> None:
    """Step 1: the box (7)-(9)/(33), rows (5), stop test (16) and braking (17), state by state."""
    _, lim, dt, q, v_prev, _, _, _, obstacles = _problem(8, 6, 2, batch=40, pairs=3)
    filt = RccFilter(lim, dt, stop_test=stop_test, scheme=scheme)  # type: ignore[arg-type]
    c = filt.constraints(q, v_prev, obstacles)
    assert c.triggered.any() or scheme == "algorithm1"
    for b in range(q.shape[0]):
        lower, upper, v_dec, rows, limits, triggered, braking = oracle_constraints(
            filt, q[b], v_prev[b], _one(obstacles, b)
        )
        if scheme == "algorithm1":
            lower = np.maximum(np.maximum(lim.v_min, v_prev[b] + lim.a_min * dt), (lim.q_min - q[b]) / dt)  # (6)
            upper = np.minimum(np.minimum(lim.v_max, v_prev[b] + lim.a_max * dt), (lim.q_max - q[b]) / dt)
            triggered, braking = np.zeros_like(triggered), np.zeros_like(braking)
        np.testing.assert_allclose(c.lower[b], lower, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c.upper[b], upper, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(c.v_dec[b], v_dec)
        np.testing.assert_allclose(c.rows[b], rows, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(c.row_limits[b], limits, rtol=1e-12)
        np.testing.assert_array_equal(c.triggered[b], triggered)
        np.testing.assert_array_equal(c.braking[b], braking)
        np.testing.assert_array_equal(c.inside[b], obstacles.distance[b] < 0)
    empty = filt.constraints(q, v_prev)
    assert empty.rows.shape == (40, 0, 6) and empty.row_limits.shape == (40, 0) and not empty.braking.any()


def test_backend_is_not_an_option() -> None:
    """There is one implementation: no ``backend`` to choose."""
    _, lim, *_ = _problem(0, 3, 2, 1, 1)
    with pytest.raises(TypeError, match="backend"):
        RccFilter(lim, 0.01, backend="numpy")  # type: ignore[call-arg]


def test_broadcasts_over_a_batch_of_jacobians_and_stays_finite_at_a_singularity() -> None:
    """One state, a batch of Jacobians: equal to one by one; a rank-1 Jacobian with a tiny damping stays finite."""
    _, lim, dt, q, v_prev, jac, target, x0, _ = _problem(5, 3, 2, batch=4, pairs=1)
    forward = linear_forward(x0, jac)
    for damping in (1e-3, 1e-9):
        filt = RccFilter(lim, dt, damping=damping)
        res = filt.operational(q[0], v_prev[0], jac, target, forward)
        assert res.command.shape == (4, 3) and res.p.shape == (4,) and res.lower.shape == (4, 3)
        for b in range(4):
            one = filt.operational(q[0], v_prev[0], jac[b], target[b], linear_forward(x0[b], jac[b]))
            np.testing.assert_array_equal(one.command, res.command[b])
            if damping == 1e-3:
                want = oracle_law(filt, q[0], v_prev[0], jac[b], target[b], linear_forward(x0[b], jac[b]), None)
                assert_matches_oracle(res, want, b)
    singular = np.array([[0.3, 0.7, 0.1], [0.6, 1.4, 0.2]]) / 3.0  # rank 1: dependent rows
    for damping in (1e-6, 1e-9, 1e-12):
        res = RccFilter(lim, dt, damping=damping).operational(
            q[0], v_prev[0], singular, np.array([1.0, 1.0]), lambda x: singular @ x
        )
        assert np.all(np.isfinite(res.command)) and np.isfinite(res.p)
        assert np.all(res.command >= res.lower - 1e-9) and np.all(res.command <= res.upper + 1e-9)

"""The bounded least squares in the box (``redundancy="lsq"``, ``rcc_gym.control.box_lsq``).

The guarantees with the option on are checked with the other properties
(``test_ivk_and_filter.py``, ``test_oracle.py`` and
``tests/envs/test_compliance.py``, parametrized over it); here: the solver
against an independent oracle (SciPy's bounded-variable least squares), its
rooms, its task error against SNS and the paper's scaling, and what it
changes in the filter.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

from rcc_gym.control import JointLimits, RccFilter
from rcc_gym.control.box_lsq import box_least_squares, box_scale_of, least_squares_in_box
from rcc_gym.control.sns import saturate_in_null_space
from tests.control.test_ivk_and_filter import linear_forward, random_limits
from tests.control.test_sns import pinned_arm

LAM2 = 1e-6


def _case(seed: int, n: int, m: int) -> tuple[np.ndarray, ...]:
    """A random task (m, n), request (m,), weights and rooms ``down ≤ 0 ≤ up`` (n,)."""
    rng = np.random.default_rng(seed)
    jac = rng.normal(size=(m, n))
    xdot = rng.normal(scale=3.0, size=m)
    w = rng.uniform(0.1, 1.0, n)
    up, down = rng.uniform(0.0, 1.0, n), -rng.uniform(0.0, 1.0, n)
    return jac, xdot, w, up, down


def _ivk(jac: np.ndarray, xdot: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The weighted damped IVK solution ``W Jᵀ(J W Jᵀ + λ²I)⁻¹ ẋ``."""
    return w * (jac.T @ np.linalg.solve(jac @ np.diag(w) @ jac.T + LAM2 * np.eye(len(xdot)), xdot))


def _objective(jac, xdot, w, nu, v):  # noqa: ANN001, ANN202
    return float(np.sum((jac @ v - xdot) ** 2) + nu * np.sum(v * v / w))


def _oracle(jac, xdot, w, nu, up, down):  # noqa: ANN001, ANN202
    """SciPy's bounded-variable least squares on ``[J; √ν W^(-1/2)] v ≈ [ẋ; 0]``."""
    a = np.vstack([jac, np.sqrt(nu) * np.diag(1.0 / np.sqrt(w))])
    b = np.concatenate([xdot, np.zeros(w.size)])
    return lsq_linear(a, b, bounds=(down, up), method="bvls", tol=1e-14).x


def _solve(jac, xdot, w, nu, up, down, start=None):  # noqa: ANN001, ANN202
    n, m = w.size, xdot.size
    v = _ivk(jac, xdot, w) if start is None else start.copy()
    passes = box_least_squares(
        jac, xdot, w, nu, up, down, v, np.empty((m, m + 1)), np.empty((3, n)), np.empty(n, np.int64)
    )
    return v, passes


@settings(max_examples=80, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 7), m=st.integers(1, 3), nu=st.sampled_from((LAM2, 1e-3, 0.2)))
def test_box_least_squares_is_the_oracle_and_stays_in_the_rooms(seed: int, n: int, m: int, nu: float) -> None:
    """The compiled active set finds SciPy's minimiser, never leaves the rooms, from any start."""
    jac, xdot, w, up, down = _case(seed, n, m)
    v, passes = _solve(jac, xdot, w, nu, up, down)
    assert np.all(v <= up) and np.all(v >= down)  # every iterate is feasible: no tolerance needed
    ref = _oracle(jac, xdot, w, nu, up, down)
    f, f_ref = _objective(jac, xdot, w, nu, v), _objective(jac, xdot, w, nu, ref)
    assert f <= f_ref + 1e-10 * (1.0 + f_ref)
    np.testing.assert_allclose(v, ref, atol=1e-5 if nu == LAM2 else 1e-7)  # unique (strictly convex)
    assert passes < 4 * n  # ended at the KKT point, not at the pass cap
    other, _ = _solve(jac, xdot, w, nu, up, down, start=np.zeros(n))  # another start, the same minimiser
    np.testing.assert_allclose(other, v, atol=1e-9)


@settings(max_examples=60, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 7), m=st.integers(1, 3))
def test_task_error_is_no_larger_than_sns_or_the_paper(seed: int, n: int, m: int) -> None:
    """Without ``μ``, the task error is at most SNS's and the paper's scaled solution's (up to the damping)."""
    jac, xdot, w, up, down = _case(seed, n, m)
    rng = np.random.default_rng(seed + 1)
    range_up, range_down = rng.random(n) < 0.7, rng.random(n) < 0.7
    ivk = _ivk(jac, xdot, w)
    paper = box_scale_of(ivk, up, down) * ivk
    sns = ivk.copy()
    starts = np.array([0, 0, m, m])
    g, work, rhs, free = np.empty((m, m + 1)), np.empty((8, n)), np.empty(2 * m), np.empty(n, bool)
    saturate_in_null_space(
        jac, xdot.copy(), starts, w, LAM2, np.empty(0), up, down, range_up, range_down, sns, g, work, rhs, free
    )
    v, _ = _solve(jac, xdot, w, LAM2, up, down)
    error = np.sum((jac @ v - xdot) ** 2)
    for other in (sns, paper):
        assert np.all(other <= up + 1e-9) and np.all(other >= down - 1e-9)  # a feasible competitor
        assert error <= np.sum((jac @ other - xdot) ** 2) + LAM2 * np.sum(other * other / w) + 1e-12


@settings(max_examples=40, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(3, 7),
    passive=st.integers(0, 2),
    second=st.booleans(),
    with_z=st.booleans(),
)
def test_levels_around_the_task_stay_in_the_rooms(seed: int, n: int, passive: int, second: bool, with_z: bool) -> None:
    """Passive obstacle rows above, a second task and ``z`` below: the increment stays in the rooms."""
    rng = np.random.default_rng(seed)
    m, m2 = 2, int(second)
    rows = passive + m + m2
    a, xd = rng.normal(size=(rows, n)), rng.normal(scale=3.0, size=rows)
    xd[:passive] = 0.0
    w = rng.uniform(0.1, 1.0, n)
    up, down = rng.uniform(0.0, 1.0, n), -rng.uniform(0.0, 1.0, n)
    z = rng.normal(size=n) if with_z else np.empty(0)
    starts = np.array([0, passive, passive + m, rows])
    v = _ivk(a[: passive + m], xd[: passive + m], w)
    least_squares_in_box(
        a, xd, starts, w, LAM2, 0.2, z, up, down, v, np.empty((rows, rows + 1)), np.empty((8, n)),
        np.empty(2 * rows), np.empty(n, np.int64),
    )  # fmt: skip
    assert np.all(v <= up + 1e-12) and np.all(v >= down - 1e-12)


def test_second_task_is_pursued_below_the_task() -> None:
    """A second task moves a free joint toward its request without changing the task's least squares."""
    jac = np.array([[1.0, 1.0, 1.0, 0.0], [1.0, -1.0, 0.5, 0.0]])
    j2 = np.array([[0.0, 0.0, 0.0, 1.0]])  # joint 3 is not in the task: all its room is the second task's
    a = np.vstack([jac, j2])
    xd = np.array([5.0, 1.0, -0.3])  # the task far beyond the rooms
    w, up, down = np.ones(4), np.full(4, 0.5), np.full(4, -0.5)
    run = []
    for starts in (np.array([0, 0, 2, 2]), np.array([0, 0, 2, 3])):
        v = _ivk(jac, xd[:2], w)
        least_squares_in_box(
            a, xd, starts, w, LAM2, 0.0, np.empty(0), up, down, v, np.empty((3, 4)), np.empty((8, 4)),
            np.empty(6), np.empty(4, np.int64),
        )  # fmt: skip
        run.append(v)
    without, with_second = run
    np.testing.assert_allclose(with_second[:3], without[:3], atol=1e-9)  # the task's part unchanged
    assert with_second[3] == pytest.approx(-0.3, abs=1e-6) and abs(without[3]) < 1e-6


def test_lsq_meets_the_task_of_a_pinned_joint() -> None:
    """Where the paper scales the task down for one pinned joint, the least squares meets it with the others."""
    p, _, _, residual = pinned_arm("scaling", 0.035)
    assert p < 0.9 and residual > 0.01  # the control
    p, command, upper, residual = pinned_arm("lsq", 0.035, lsq_damping=0.0)
    assert p == 1.0 and residual < 1e-5
    assert command[0] == pytest.approx(upper[0], abs=1e-12) and np.all(command <= upper + 1e-12)


def test_lsq_changes_nothing_when_the_task_fits() -> None:
    """Where the paper's ``v_b`` fits (``p = 1``) the command is the paper's, bit for bit."""
    rng = np.random.default_rng(7)
    lim = random_limits(rng, 5)
    jac, x0 = rng.normal(size=(32, 2, 5)), rng.normal(size=(32, 2))
    forward = linear_forward(x0, jac)
    q, v_prev = rng.uniform(lim.q_min, lim.q_max, (32, 5)), np.zeros((32, 5))
    target = forward(q) + rng.normal(scale=5e-4, size=(32, 2))  # a mix of requests that fit and that do not
    a = RccFilter(lim, 0.01).operational(q, v_prev, jac, target, forward)
    b = RccFilter(lim, 0.01, redundancy="lsq").operational(q, v_prev, jac, target, forward)
    fits = a.p == 1.0
    assert 8 < fits.sum() < 32  # both kinds present
    np.testing.assert_array_equal(a.command[fits], b.command[fits])


def test_lsq_is_continuous_across_the_edge_of_the_box() -> None:
    """A request swept through the point where the paper's ``v_b`` stops fitting: the command moves smoothly."""
    dt = 0.01
    lim = JointLimits.symmetric([2.0] * 4, [1.0] * 4, 5.0)
    jac = np.array([[1.0, 0.6, 0.3, 0.1], [0.0, 0.8, -0.5, 0.2]])
    forward = linear_forward(np.zeros(2), jac)
    q, v_prev = np.array([1.98, 0.2, -0.3, 0.0]), np.array([0.2, 0.1, 0.0, -0.1])
    scales = np.linspace(0.0, 3.0, 601)

    def largest_step(redundancy: str) -> float:
        filt = RccFilter(lim, dt, redundancy=redundancy)  # type: ignore[arg-type]
        request = [forward(q) + s * np.array([0.004, 0.001]) for s in scales]
        commands = np.array([filt.operational(q, v_prev, jac, x, forward).command for x in request])
        return float(np.abs(np.diff(commands, axis=0)).max())

    p = np.array(
        [RccFilter(lim, dt).operational(q, v_prev, jac, forward(q) + s * np.array([0.004, 0.001]), forward).p
         for s in scales]
    )  # fmt: skip
    assert (p == 1.0).any() and (p < 0.5).any()  # the sweep crosses the edge
    assert largest_step("lsq") < 0.006  # [rad/s] per step of the sweep
    assert largest_step("sns_full") > 0.006  # the control: SNS at every bound jumps from one set to another


def test_rooms_without_zero_give_no_increment() -> None:
    """``q_b`` outside its box (a state set from outside, rounding): ``v_b = 0``, the filter's fallback decides."""
    jac, xdot, w = np.array([[1.0, 0.5, 0.2]]), np.array([2.0]), np.ones(3)
    up, down = np.array([-0.1, 1.0, 1.0]), np.array([-0.3, -1.0, -1.0])  # joint 0's room excludes 0
    assert box_scale_of(np.array([0.0, 2.0, 0.0]), up, down) == 0.0  # no scale fits, and no division by zero
    v = np.array([0.0, 2.0, 0.0])
    least_squares_in_box(
        jac, xdot, np.array([0, 0, 1, 1]), w, LAM2, 0.2, np.empty(0), up, down, v, np.empty((1, 2)),
        np.empty((8, 3)), np.empty(2), np.empty(3, np.int64),
    )  # fmt: skip
    np.testing.assert_array_equal(v, 0.0)

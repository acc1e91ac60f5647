"""Saturation in the null space (``redundancy="sns"``) and the graded stop-bound braking (``braking="graded"``).

The guarantees with both options on are checked with the other properties
(``test_ivk_and_filter.py``, ``test_oracle.py``, parametrized over them);
here: what the options change, against an independent NumPy reference of SNS.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcc_gym.control import JointLimits, RccFilter, braking_displacement, stop_travel_bound
from rcc_gym.control.filter import _RELEASE
from rcc_gym.control.obstacles import graded_brake_into
from rcc_gym.control.sns import saturate_in_null_space, task_scale_of
from rcc_gym.errors import InvalidConfigError
from tests.control.test_ivk_and_filter import linear_forward, random_limits

LAM2 = 1e-6


def reference_sns(jac, xdot, w, up, down, range_up, range_down):  # noqa: ANN001, ANN201
    """SNS with plain NumPy (LU solves), one task level: ``v_b`` and the task scale (see ``rcc_gym.control.sns``)."""
    n = w.size

    def solve(weights, rhs):  # W Jᵀ (J W Jᵀ + λ²I)⁻¹ rhs
        return weights * (jac.T @ np.linalg.solve(jac @ np.diag(weights) @ jac.T + LAM2 * np.eye(len(rhs)), rhs))

    free, v_sat, weights = np.ones(n, bool), np.zeros(n), w.copy()
    a, b = solve(weights, xdot), np.zeros(n)
    best, s_best = np.zeros(n), -1.0
    for _ in range(n):
        hi = np.full(n, np.inf)
        lo = np.full(n, -np.inf)
        pos, neg = free & (a > 0), free & (a < 0)
        hi[pos], lo[pos] = (up - b)[pos] / a[pos], (down - b)[pos] / a[pos]
        hi[neg], lo[neg] = (down - b)[neg] / a[neg], (up - b)[neg] / a[neg]
        still = free & (a == 0)
        outside = np.any(still & ((b > up) | (b < down)))
        s_hi = min(1.0, hi.min())
        s = -1.0 if outside or max(0.0, lo.max()) > s_hi or s_hi < 0 else s_hi
        if s >= 1.0:
            return a + b, 1.0
        if s > s_best:
            s_best, best = s, s * a + b
        if outside or hi.min() >= 1.0:
            break
        j = int(np.argmin(hi))
        upward = a[j] > 0
        if not (range_up[j] if upward else range_down[j]):
            break
        free[j], weights[j], v_sat[j] = False, 0.0, up[j] if upward else down[j]
        if np.count_nonzero(weights > 0) < jac.shape[0]:
            break
        a = solve(weights, xdot)
        b = v_sat - solve(weights, jac @ v_sat)
    return best, max(s_best, 0.0)


def test_task_scale_of_is_the_largest_scale_in_the_room() -> None:
    up, down, free = np.array([1.0, 1.0]), np.array([-1.0, -1.0]), np.ones(2, bool)
    s, j = task_scale_of(np.array([4.0, 1.0]), np.zeros(2), up, down, free)
    assert s == 0.25 and j == 0
    s, j = task_scale_of(np.array([0.5, -0.5]), np.zeros(2), up, down, free)
    assert s == 1.0 and j == -1  # fits
    s, _ = task_scale_of(np.array([0.0, 1.0]), np.array([2.0, 0.0]), up, down, free)
    assert s == -1.0  # b itself leaves the room
    free[0] = False  # a saturated joint does not count
    assert task_scale_of(np.array([4.0, 1.0]), np.zeros(2), up, down, free)[0] == 1.0


@settings(max_examples=60, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 7), m=st.integers(1, 3))
def test_sns_matches_a_numpy_reference(seed: int, n: int, m: int) -> None:
    """The compiled SNS is the NumPy reference above on random problems, and stays in the rooms."""
    rng = np.random.default_rng(seed)
    jac = rng.normal(size=(m, n))
    xdot = rng.normal(scale=3.0, size=m)
    w = rng.uniform(0.2, 1.0, n)
    up, down = rng.uniform(0.0, 1.0, n), -rng.uniform(0.0, 1.0, n)
    range_up, range_down = rng.random(n) < 0.7, rng.random(n) < 0.7
    v = w * (jac.T @ np.linalg.solve(jac @ np.diag(w) @ jac.T + LAM2 * np.eye(m), xdot))  # the first pass
    starts = np.array([0, 0, m, m])
    g, work, rhs, free = np.empty((m, m + 1)), np.empty((8, n)), np.empty(2 * m), np.empty(n, bool)
    s = saturate_in_null_space(
        jac, xdot.copy(), starts, w, LAM2, np.empty(0), up, down, range_up, range_down, v, g, work, rhs, free
    )
    expected, s_ref = reference_sns(jac, xdot, w, up, down, range_up, range_down)
    np.testing.assert_allclose(v, expected, rtol=1e-7, atol=1e-9)
    assert s == pytest.approx(s_ref, abs=1e-9)
    assert np.all(v <= up + 1e-9) and np.all(v >= down - 1e-9)


def pinned_arm(redundancy: str, w: float, **options: float) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Joint 0 at its upper limit at rest, the task asks it to go on up: (p, command, box upper, task residual)."""
    dt = 0.01
    lim = JointLimits.symmetric([1.0, 1.0, 1.0], [1.0, 1.0, 1.0], 5.0)
    jac = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 0.5]])
    forward = linear_forward(np.zeros(2), jac)
    q, v_prev = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.3, 0.3])
    xdot = jac @ np.array([w, 0.3, 0.3])
    filt = RccFilter(lim, dt, redundancy=redundancy, **options)  # type: ignore[arg-type]
    res = filt.operational(q, v_prev, jac, forward(q) + xdot * dt, forward)
    return float(res.p), res.command, res.upper, float(np.linalg.norm(jac @ res.command - xdot))


def test_sns_redistributes_the_task_of_a_pinned_joint() -> None:
    """The paper's scaling shrinks the whole task for one pinned joint; SNS moves it to the other joints."""
    p, command, upper, residual = pinned_arm("scaling", 0.035)
    assert p < 0.9 and residual > 0.01  # the control: the scaled command misses the task velocity
    p, command, upper, residual = pinned_arm("sns", 0.035)
    assert p == pytest.approx(1.0) and residual < 1e-6  # met by joints 1 and 2
    assert command[0] == pytest.approx(upper[0], abs=1e-12)  # joint 0 saturated at its bound
    assert np.all(command <= upper + 1e-12)


def test_sns_changes_nothing_when_the_task_fits() -> None:
    """Where the paper's ``v_b`` fits (``p = 1``) SNS returns it bit for bit."""
    paper, sns = pinned_arm("scaling", 0.0), pinned_arm("sns", 0.0)
    assert paper[0] == sns[0] == 1.0
    np.testing.assert_array_equal(paper[1], sns[1])
    rng = np.random.default_rng(7)
    lim = random_limits(rng, 5)
    jac, x0 = rng.normal(size=(32, 2, 5)), rng.normal(size=(32, 2))
    forward = linear_forward(x0, jac)
    q, v_prev = rng.uniform(lim.q_min, lim.q_max, (32, 5)), np.zeros((32, 5))
    target = forward(q) + rng.normal(scale=1e-4, size=(32, 2))  # small requests: mostly p = 1
    a = RccFilter(lim, 0.01).operational(q, v_prev, jac, target, forward)
    b = RccFilter(lim, 0.01, redundancy="sns").operational(q, v_prev, jac, target, forward)
    fits = a.p == 1.0
    assert fits.sum() > 8
    np.testing.assert_array_equal(a.command[fits], b.command[fits])


def test_sns_keeps_the_second_task_of_the_hierarchy() -> None:
    """With a joint saturated, the first task is still met and the second (23) still pursued below it."""
    dt = 0.01
    lim = JointLimits.symmetric([1.0] * 4, [1.0] * 4, 5.0)
    jac = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, -1.0, 0.5, 0.2]])
    forward = linear_forward(np.zeros(2), jac)
    q, v_prev = np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.3, 0.3, 0.0])
    xdot = jac @ np.array([0.03, 0.3, 0.3, 0.0])
    j2, x2 = np.array([[0.0, 0.0, 0.0, 1.0]]), np.array([-0.03])  # second task: joint 3 at -0.03 rad/s
    filt = RccFilter(lim, dt, redundancy="sns")
    target = forward(q) + xdot * dt
    with_second = filt.operational(q, v_prev, jac, target, forward, secondary=(j2, x2))
    without = filt.operational(q, v_prev, jac, target, forward)
    assert with_second.p == pytest.approx(1.0)
    np.testing.assert_allclose(jac @ with_second.command, xdot, atol=1e-6)  # the first task, met
    assert abs(with_second.command[3] + 0.03) < abs(without.command[3] + 0.03) - 0.01  # the second, pursued
    assert with_second.command[0] == pytest.approx(with_second.upper[0], abs=1e-12)


def _graded_case(distance: float, release: float | None = None, v_prev: tuple[float, ...] = (0.8, -0.6, 0.4)) -> tuple:
    lim = JointLimits.symmetric([3.0] * 3, [1.0] * 3, 5.0)
    dt, envelope = 0.01, 0.01
    reach = np.array([[1.0, 0.6, 0.0]])  # joint 2 does not move the link
    rows = np.array([[0.5, -0.3, 0.0]])  # (5): joint 0 turning + and joint 1 turning - approach the obstacle
    v = np.array(v_prev)
    lower, upper = v - 5.0 * dt, v + 5.0 * dt
    v_dec = np.where(v > 0.0, np.maximum(lower, 0.0), np.minimum(upper, 0.0))  # (12)-(13) away from the range limits
    braking = np.array([True, True, False])
    d = np.array([distance])
    lo, hi = lower.copy(), upper.copy()
    tau = graded_brake_into(
        reach, lo, hi, braking, v_dec, d, np.array([True]), envelope, lim.a_min, lim.a_max, dt,
        np.empty(1), np.empty(3), np.empty(3), rows, envelope if release is None else release, np.empty(3),
        np.empty(3),
    )  # fmt: skip
    return lim, dt, envelope, reach, lower, upper, v_dec, d, lo, hi, tau


def test_graded_braking_is_a_speed_cap_that_keeps_the_travel_bound() -> None:
    """A fired test tightens the braking joints to the widest cap with ``δ⁺ ≤ d - e``; with none, ``v_dec``."""
    lim, dt, envelope, reach, lower, upper, v_dec, d, lo, hi, tau = _graded_case(0.1)
    assert 0.0 < tau < 1.0
    assert stop_travel_bound(reach, lo, hi, lim, dt)[0] <= d[0] - envelope  # the untriggered case's condition
    assert stop_travel_bound(reach, lower, upper, lim, dt)[0] > d[0] - envelope  # the test did fire
    assert np.all(lo <= v_dec) and np.all(v_dec <= hi)  # v_dec kept: the box is not empty
    assert lo[2] == lower[2] and hi[2] == upper[2]  # the joint that does not move the link keeps its interval
    assert hi[0] > v_dec[0] and lo[1] < v_dec[1]  # room beyond the pin: the arm need not brake at full
    brake = np.abs(braking_displacement(v_dec, lim, dt))
    tight = float(reach[0] @ (np.abs(v_dec) * dt + brake))  # δ⁺ of the pin
    *_, lo, hi, tau = _graded_case(tight + envelope - 1e-4)  # no cap but the pin fits
    assert tau == 0.0
    np.testing.assert_array_equal(lo[:2], v_dec[:2])
    np.testing.assert_array_equal(hi[:2], v_dec[:2])


def test_a_released_link_at_the_envelope_may_move_away_only() -> None:
    """At rest on the envelope no cap fits: pinned, unless ``release`` opens the sides that move the link away."""
    lim, dt, envelope, reach, lower, upper, v_dec, d, lo, hi, tau = _graded_case(0.01, v_prev=(0.0, 0.0, 0.2))
    assert tau == 0.0 and np.all(lo[:2] == 0.0) and np.all(hi[:2] == 0.0)  # pinned at rest: frozen
    release = 0.005
    *_, lo, hi, tau = _graded_case(0.01, release, v_prev=(0.0, 0.0, 0.2))
    assert tau < 0.0  # a released cap
    assert hi[0] == 0.0 and lo[0] < 0.0  # joint 0: only the side that moves the link away
    assert lo[1] == 0.0 and hi[1] > 0.0  # joint 1: the same, the other way round
    assert lo[2] == lower[2] and hi[2] == upper[2]  # the joint that does not move the link keeps its interval
    assert stop_travel_bound(reach, lo, hi, lim, dt)[0] <= d[0] - release  # the invariant with release for e
    *_, lo, hi, tau = _graded_case(release, release, v_prev=(0.0, 0.0, 0.2))
    assert tau == 0.0 and np.all(lo[:2] == 0.0) and np.all(hi[:2] == 0.0)  # at the released clearance: pinned
    # just outside the envelope: the envelope's cap toward the obstacle, a wider one away from it
    *_, lo, hi, tau = _graded_case(0.0101, release, v_prev=(0.0, 0.0, 0.2))
    assert tau < 0.0 and 0.0 < hi[0] < -lo[0] and 0.0 < -lo[1] < hi[1]
    assert stop_travel_bound(reach, lo, hi, lim, dt)[0] <= d[0] - release
    # moving toward the obstacle, the released side brakes at full deceleration
    *_, v_dec, _, lo, hi, tau = _graded_case(0.01, release, v_prev=(0.02, 0.0, 0.2))
    assert tau < 0.0 and hi[0] == v_dec[0] == 0.0 and lo[0] < 0.0


def test_release_is_a_clearance_below_the_envelope() -> None:
    lim = JointLimits.symmetric([3.0] * 3, [1.0] * 3, 5.0)
    for release, kept in ((0.0, 0.0), (0.004, 0.004), (0.02, 0.01), (None, 0.01)):  # >= envelope: no release
        flt = RccFilter(lim, 0.01, stop_test="bound", braking="graded", envelope=0.01, release=release)
        assert flt._cfg[_RELEASE] == kept  # what the compiled brake reads
    for bad in (-0.001, float("nan"), "5 mm"):
        with pytest.raises(InvalidConfigError, match="release"):
            RccFilter(lim, 0.01, stop_test="bound", braking="graded", release=bad)

r"""The joint box (7), (8), (9)/(33) and the compatibility claim of II-C.

Property tests: random (asymmetric) limits, ``dt`` in [1 ms, 0.1 s], start
states at rest, command sequences drawn from the box by four policies. At
every step they check that the box is not empty, that the executed motion
(27) stays within the position, velocity and acceleration limits, and (for
``U⁺``) that the maximal-deceleration velocity (12)-(13) lies in the box.

One hypothesis example simulates ``BATCH x JOINTS`` independent joints for
``STEPS`` iterations at once (the core broadcasts over ``(..., n)``); the
number of joint-steps actually simulated is counted and asserted.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rcc_gym.control import (
    JointLimits,
    acceleration_bounds,
    compatible_bound,
    joint_box,
    max_deceleration_velocity,
    position_bounds_compatible,
    position_bounds_intuitive,
)

TOL = 1e-9
"""Slack [rad/s] on velocity bounds and [rad] on positions.

The quantities involved are at most ~1e2 in magnitude, so one rounding costs
at most ~1e2·2.2e-16 ≈ 2e-14, and a step chains a few tens of operations:
1e-9 is far above rounding noise yet far below the smallest real violation a
broken bound would cause (the compatibility margins scale with ``A·dt²``,
at least 1e-7 here). It matches ``rcc_gym.control.BOX_TOLERANCE``.
"""

BATCH, JOINTS, STEPS = 4, 64, 200
EXAMPLES = 60
MIN_JOINT_STEPS = 100_000
POLICIES = ("upper", "lower", "bang-bang", "uniform")


# -- random problems ----------------------------------------------------------------------


def _log_uniform(rng: np.random.Generator, lo: float, hi: float, size: int) -> np.ndarray:
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size))


def random_limits(rng: np.random.Generator, n: int) -> JointLimits:
    """Asymmetric limits spanning several decades; ranges as narrow as 1e-4 rad."""
    width = _log_uniform(rng, 1e-4, 5.0, n)
    centre = rng.uniform(-2.0, 2.0, n)
    split = rng.uniform(0.05, 0.95, n)
    return JointLimits(
        q_min=centre - split * width,
        q_max=centre + (1.0 - split) * width,
        v_min=-_log_uniform(rng, 1e-2, 10.0, n),
        v_max=_log_uniform(rng, 1e-2, 10.0, n),
        a_min=-_log_uniform(rng, 1e-1, 100.0, n),
        a_max=_log_uniform(rng, 1e-1, 100.0, n),
    )


def thin_layers(lim: JointLimits, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Depths [rad] of the layers ``D < A·dt²/8`` where the printed ``U`` is negative."""
    return lim.a_max * dt * dt / 8.0, -lim.a_min * dt * dt / 8.0


def random_start(rng: np.random.Generator, lim: JointLimits, dt: float, shape: tuple[int, ...]) -> np.ndarray:
    """Positions at rest inside the closed limits, mixing four kinds of start.

    Uniform in the range; exactly on a limit; inside the thin layer ``D < A·dt²/8``
    next to a limit; within five such layer depths of a limit.
    """
    low_layer, high_layer = thin_layers(lim, dt)
    width = lim.q_max - lim.q_min
    kind = rng.integers(0, 4, shape)
    at_top = rng.random(shape) < 0.5
    uniform = rng.uniform(lim.q_min, lim.q_max, shape)
    on_limit = np.where(at_top, lim.q_max, lim.q_min)
    depth = np.where(at_top, high_layer, low_layer) * rng.random(shape)
    near = 5.0 * np.maximum(high_layer, low_layer) * rng.random(shape)
    offset = np.minimum(np.where(kind == 2, depth, near), width)
    from_limit = np.where(at_top, lim.q_max - offset, lim.q_min + offset)
    return np.select([kind == 0, kind == 1], [uniform, on_limit], from_limit)


def start_outside_thin_layers(
    rng: np.random.Generator, lim: JointLimits, dt: float, shape: tuple[int, ...]
) -> tuple[JointLimits, np.ndarray]:
    """Limits and start for the printed ``U``: positions at rest out of both thin layers.

    Ranges too narrow to hold both layers are widened (the layers are where ``U``
    as printed fails, see the targeted tests below).
    """
    low_layer, high_layer = thin_layers(lim, dt)
    room = low_layer + high_layer
    q_max = np.maximum(lim.q_max, lim.q_min + 4.0 * room)
    lim = JointLimits(lim.q_min, q_max, lim.v_min, lim.v_max, lim.a_min, lim.a_max)
    lo, hi = lim.q_min + 1.0001 * low_layer, lim.q_max - 1.0001 * high_layer
    return lim, rng.uniform(lo, hi, shape)


# -- command policies ---------------------------------------------------------------------

Policy = Callable[[np.ndarray, np.ndarray], np.ndarray]


def make_policy(name: str, rng: np.random.Generator, shape: tuple[int, ...], switch: float) -> Policy:
    """A rule choosing the next command in ``[lower, upper]``."""
    if name == "upper":
        return lambda lower, upper: upper
    if name == "lower":
        return lambda lower, upper: lower
    if name == "uniform":
        return lambda lower, upper: lower + rng.random(shape) * (upper - lower)
    side = rng.random(shape) < 0.5

    def bang_bang(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        nonlocal side
        side = side ^ (rng.random(shape) < switch)  # random switching schedule
        return np.where(side, upper, lower)

    return bang_bang


# -- the simulation and its checks ---------------------------------------------------------


@dataclass
class Tally:
    """Joint-steps simulated and violations found, per check."""

    joint_steps: int = 0
    empty: int = 0
    position: int = 0
    velocity: int = 0
    acceleration: int = 0
    v_dec_outside: int = 0

    def violations(self) -> dict[str, int]:
        return {k: v for k, v in vars(self).items() if k != "joint_steps"}


def simulate(
    lim: JointLimits,
    dt: float,
    q: np.ndarray,
    policy: Policy,
    steps: int,
    variant: str,
    tally: Tally,
    position_form: str = "compatible",
) -> None:
    """Run (27) from rest with commands from ``policy`` and count every violation."""
    v_prev = np.zeros_like(q)
    for _ in range(steps):
        lower, upper = joint_box(q, v_prev, lim, dt, position_form, variant)  # type: ignore[arg-type]
        v_dec = max_deceleration_velocity(v_prev, lim, dt)
        v = np.minimum(np.maximum(policy(lower, upper), lower), upper)
        q_next = q + v * dt  # executed motion (27)
        tally.joint_steps += q.size
        tally.empty += int(np.count_nonzero(lower > upper + TOL))
        tally.v_dec_outside += int(np.count_nonzero((v_dec < lower - TOL) | (v_dec > upper + TOL)))
        tally.position += int(np.count_nonzero((q_next > lim.q_max + TOL) | (q_next < lim.q_min - TOL)))
        tally.velocity += int(np.count_nonzero((v > lim.v_max + TOL) | (v < lim.v_min - TOL)))
        dv = v - v_prev  # acceleration (v(k) - v(k-1))/dt, compared in [rad/s]
        tally.acceleration += int(np.count_nonzero((dv > lim.a_max * dt + TOL) | (dv < lim.a_min * dt - TOL)))
        q, v_prev = q_next, v


PROPERTY_SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
DT = st.floats(min_value=1e-3, max_value=0.1, allow_nan=False)
SEED = st.integers(min_value=0, max_value=2**32 - 1)
SWITCH = st.floats(min_value=0.01, max_value=0.9)


def _report(label: str, tally: Tally) -> None:
    print(f"\n[{label}] {tally.joint_steps} random joint-steps, violations {tally.violations()}")


@pytest.mark.parametrize("policy", POLICIES)
def test_u_plus_box_is_compatible(policy: str, record_property: Callable[[str, object], None]) -> None:
    """``U⁺`` (default): every check holds, including ``v_dec`` in the box (II-C)."""
    tally = Tally()

    @PROPERTY_SETTINGS
    @given(dt=DT, seed=SEED, switch=SWITCH)
    def run(dt: float, seed: int, switch: float) -> None:
        rng = np.random.default_rng(seed)
        lim = random_limits(rng, JOINTS)
        q0 = random_start(rng, lim, dt, (BATCH, JOINTS))
        before = tally.violations()
        simulate(lim, dt, q0, make_policy(policy, rng, q0.shape, switch), STEPS, "U+", tally)
        new = {k: v - before[k] for k, v in tally.violations().items() if v > before[k]}
        assert not new, f"dt={dt}, seed={seed}: {new}"

    run()
    _report(f"U+ {policy}", tally)
    record_property("joint_steps", tally.joint_steps)
    assert tally.joint_steps >= MIN_JOINT_STEPS
    assert not any(tally.violations().values())


@pytest.mark.parametrize("policy", POLICIES)
def test_printed_u_box_is_never_empty_outside_thin_layers(
    policy: str, record_property: Callable[[str, object], None]
) -> None:
    """``U`` as printed: box never empty and limits held, from starts out of the thin layers.

    Only those checks are claimed for ``U``; ``v_dec`` is counted (and printed) but not
    asserted. Starts inside a layer can empty the box: see the targeted tests below.
    """
    tally = Tally()

    @PROPERTY_SETTINGS
    @given(dt=DT, seed=SEED, switch=SWITCH)
    def run(dt: float, seed: int, switch: float) -> None:
        rng = np.random.default_rng(seed)
        lim, q0 = start_outside_thin_layers(rng, random_limits(rng, JOINTS), dt, (BATCH, JOINTS))
        simulate(lim, dt, q0, make_policy(policy, rng, q0.shape, switch), STEPS, "U", tally)
        bad = {k: v for k, v in tally.violations().items() if k != "v_dec_outside" and v}
        assert not bad, f"dt={dt}, seed={seed}: {bad}"

    run()
    _report(f"U {policy}", tally)
    record_property("joint_steps", tally.joint_steps)
    assert tally.joint_steps >= MIN_JOINT_STEPS


def test_simulation_detects_a_broken_bound() -> None:
    """The checks can fail: with the intuitive form (6) the same runs violate limits."""
    tally = Tally()
    rng = np.random.default_rng(7)
    lim = random_limits(rng, JOINTS)
    q0 = random_start(rng, lim, 0.01, (BATCH, JOINTS))
    simulate(lim, 0.01, q0, make_policy("upper", rng, q0.shape, 0.1), STEPS, "U+", tally, "intuitive")
    assert tally.empty > 0
    assert tally.acceleration > 0


# -- the thin layer D < A·dt²/8: U versus U⁺ ------------------------------------------------


LIM_1 = JointLimits(
    q_min=np.array([-1.0]),
    q_max=np.array([1.0]),
    v_min=np.array([-2.0]),
    v_max=np.array([2.0]),
    a_min=np.array([-5.0]),
    a_max=np.array([5.0]),
)
DT_1 = 0.01


def test_u_is_negative_only_in_the_thin_layer() -> None:
    a = 5.0
    layer = a * DT_1**2 / 8.0  # s = 1/2
    d = np.array([0.0, 0.25 * layer, 0.99 * layer, 1.01 * layer, 10 * layer])
    u = compatible_bound(d, np.full(5, a), DT_1, "U")
    assert u[0] == 0.0
    assert np.all(u[1:3] < 0.0)
    assert np.all(u[3:] > 0.0)
    np.testing.assert_array_equal(compatible_bound(d, np.full(5, a), DT_1, "U+"), np.maximum(u, 0.0))


def test_printed_u_puts_v_dec_outside_the_box_in_the_thin_layer() -> None:
    """A joint at rest at ``D = A·dt²/32`` (s = 1/4): ``U < 0 = v_dec`` with ``U``, not with ``U⁺``."""
    q = LIM_1.q_max - 5.0 * DT_1**2 / 32.0
    v_prev = np.zeros(1)
    v_dec = max_deceleration_velocity(v_prev, LIM_1, DT_1)
    assert v_dec[0] == 0.0
    lower, upper = joint_box(q, v_prev, LIM_1, DT_1, "compatible", "U")
    assert lower[0] <= upper[0] < v_dec[0]  # non-empty, but v_dec outside
    np.testing.assert_allclose(upper, -0.05 * 5.0 * DT_1, rtol=1e-12)  # U = -A·dt/20 at s = 1/4
    lower, upper = joint_box(q, v_prev, LIM_1, DT_1, "compatible", "U+")
    assert lower[0] <= v_dec[0] <= upper[0]


def test_printed_u_can_empty_the_box_in_the_thin_layer() -> None:
    """Found while writing the property test: ``U`` is not even compatible from every start at rest.

    (a) a velocity limit smaller than ``|U|``: ``v_min = -1e-3 > U = -2.5e-3``;
    (b) a range narrower than both thin layers: ``-U(D') > 0 > U(D)``.
    ``U⁺`` keeps 0 in the box in both cases.
    """
    slow = JointLimits(LIM_1.q_min, LIM_1.q_max, np.array([-1e-3]), LIM_1.v_max, LIM_1.a_min, LIM_1.a_max)
    q = LIM_1.q_max - 5.0 * DT_1**2 / 32.0
    narrow = JointLimits(np.array([0.0]), np.array([2e-5]), LIM_1.v_min, LIM_1.v_max, LIM_1.a_min, LIM_1.a_max)
    for lim, q0 in ((slow, q), (narrow, np.array([1e-5]))):
        lower, upper = joint_box(q0, np.zeros(1), lim, DT_1, "compatible", "U")
        assert lower[0] > upper[0] + TOL
        lower, upper = joint_box(q0, np.zeros(1), lim, DT_1, "compatible", "U+")
        assert lower[0] <= 0.0 <= upper[0]


# -- the intuitive position form (6) and the paper's Fig. 4 ----------------------------------


def test_fig4_intuitive_intervals_are_disjoint() -> None:
    """Fig. 4: 1 cm from the limit at 2 rad/s, 5 rad/s², dt = 0.01 s.

    Position (6): ``v <= (q_max - q)/dt = 1 rad/s``; acceleration (8):
    ``v >= 2 - 5·0.01 = 1.95 rad/s``. The intervals are disjoint.
    """
    q = np.array([0.99])
    v_prev = np.array([2.0])
    _, pos_hi = position_bounds_intuitive(q, LIM_1, DT_1)
    acc_lo, _ = acceleration_bounds(v_prev, LIM_1, DT_1)
    np.testing.assert_allclose([pos_hi[0], acc_lo[0]], [1.0, 1.95], rtol=1e-12)
    lower, upper = joint_box(q, v_prev, LIM_1, DT_1, "intuitive")
    assert lower[0] > upper[0] + 0.9  # empty by almost 1 rad/s


def test_fig4_state_is_unreachable_with_the_compatible_form() -> None:
    """The same state cannot be reached by commands in the compatible box.

    To be at ``q = 0.99`` with ``v(k-1) = 2`` the joint must have been at
    ``q - 2·dt = 0.97`` and commanded 2 rad/s there, above the compatible bound
    (33) ``U(0.03, 5) ≈ 0.48``. Conversely, driving at the box's upper end from
    rest the joint never meets an empty box (the property test shows it for any
    policy) and its speed at 1 cm from the limit is far below 2 rad/s.
    """
    q_before = np.array([0.97])
    _, upper_before = position_bounds_compatible(q_before, LIM_1, DT_1)
    assert upper_before[0] < 0.5
    # Drive full speed toward the limit and record the speed once within 1 cm.
    q, v_prev = np.array([-1.0]), np.zeros(1)
    speeds = []
    for _ in range(600):
        lower, upper = joint_box(q, v_prev, LIM_1, DT_1)
        assert lower[0] <= upper[0] + TOL
        if LIM_1.q_max[0] - q[0] <= 0.01:
            speeds.append(v_prev[0])
        q, v_prev = q + upper * DT_1, upper
    assert speeds and max(speeds) < 0.35  # sqrt(2·A·D) at 1 cm is 0.32 rad/s


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.05])
def test_position_limit_has_an_effect(dt: float) -> None:
    """Full speed toward a limit: the intuitive form breaks, the compatible one holds."""
    counts = {}
    for form in ("intuitive", "compatible"):
        tally = Tally()
        q0 = np.array([[-0.9]])
        simulate(LIM_1, dt, q0, make_policy("upper", np.random.default_rng(0), q0.shape, 0.0), 3000, "U+", tally, form)
        counts[form] = tally
    intuitive, compatible = counts["intuitive"], counts["compatible"]
    assert intuitive.empty + intuitive.acceleration + intuitive.position > 0
    assert not any(compatible.violations().values())

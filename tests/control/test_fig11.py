"""Fig. 11 (Appendix A): braking into a position limit under (33) and under the bound of ref. [6]."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcc_gym.control import compatible_bound
from rcc_gym.paper.fig11 import (
    A_MIN,
    DT,
    brake_into_limit,
    compatible,
    make_fig11,
    ref6_bound,
    scan_start_distances,
)

TOL = 1e-9
"""Slack [rad/s²·s = rad/s] on the needed velocity change ``|Δv|``, divided by ``dt`` for accelerations."""

STARTS = np.linspace(0.35, 0.65, 301)


def test_ref6_bound_is_the_integer_minimum_of_29() -> None:
    """Brute force over s = 1..2000 of (29) where ``s_R >= 1``; 0 where ``s_R < 1``."""
    a, dt = -A_MIN, DT
    d = np.concatenate([np.linspace(0.0, 0.01, 101), np.linspace(0.01, 3.0, 400)])
    s = np.arange(1, 2001, dtype=float)[:, None]
    brute = np.min(d / (s * dt) + 0.5 * (s - 1.0) * a * dt, axis=0)
    s_real = np.sqrt(2 * a * d) / (a * dt)
    expected = np.where(s_real < 1.0, 0.0, brute)
    np.testing.assert_allclose(ref6_bound(d, a, dt), expected, rtol=1e-12, atol=1e-15)


def test_compatible_is_u_plus() -> None:
    d = np.linspace(0.0, 1.0, 50)
    np.testing.assert_array_equal(compatible(d, 2.0, 0.05), compatible_bound(d, np.full(50, 2.0), 0.05, "U+"))


def test_both_bounds_admit_the_scanned_starts() -> None:
    """Every scanned start at 1 rad/s is allowed by both bounds (a fair comparison)."""
    assert np.all(compatible(STARTS, -A_MIN, DT) >= 1.0)
    assert np.all(ref6_bound(STARTS, -A_MIN, DT) >= 1.0)


def test_compatible_bound_never_needs_more_than_the_limit() -> None:
    run = brake_into_limit(compatible, 0.34, 1.0)
    assert run.peak_deceleration <= -A_MIN + TOL / DT
    assert np.all(run.distance >= 0.0)
    assert run.velocity[-1] < 1e-3  # it did brake to (nearly) rest within the run
    peaks = scan_start_distances(compatible, STARTS, 1.0)
    assert np.all(peaks <= -A_MIN + TOL / DT)
    assert peaks.min() > 0.8 * -A_MIN  # and it does use most of the braking capability


def test_ref6_bound_exceeds_the_limit() -> None:
    """The Annex's remark: the ``v <= 0`` rule of [6] for ``s_R < 1`` can need more than ``|a_min|``."""
    run = brake_into_limit(ref6_bound, 0.34, 1.0)
    np.testing.assert_allclose(run.peak_deceleration, 2.6, rtol=1e-9)  # 30 % over 2 rad/s²
    peaks = scan_start_distances(ref6_bound, STARTS, 1.0)
    over = peaks > -A_MIN + TOL / DT
    assert 0.3 < over.mean() < 0.7  # about half of the starts
    assert peaks.max() > 1.4 * -A_MIN


@settings(max_examples=200, deadline=None, database=None)
@given(
    decel=st.floats(0.1, 100.0),
    dt=st.floats(1e-3, 0.1),
    ratio=st.floats(0.01, 60.0),
    margin=st.floats(1.0, 5.0),
)
def test_compatible_braking_property(decel: float, dt: float, ratio: float, margin: float) -> None:
    """Any braking constant, period and speed: (33) needs at most ``A`` and never crosses the limit.

    ``speed = ratio·A·dt``: from a hundredth of a step's braking to 60 steps of it.

    The start is admissible: ``D₀`` is ``margin`` times the smallest power-of-1.5
    multiple of the continuous stopping distance with ``speed <= U⁺(D₀)``.
    """
    speed = ratio * decel * dt
    d0 = speed**2 / (2.0 * decel)
    while float(compatible(np.array(d0), decel, dt)) < speed:
        d0 *= 1.5
    d0 *= margin
    steps = int(np.ceil(speed / (decel * dt))) + int(np.ceil(d0 / (speed * dt))) + 10
    run = brake_into_limit(compatible, d0, speed, decel, dt, steps)
    assert np.all(run.acceleration >= -decel - TOL / dt)
    assert np.all(run.acceleration <= TOL / dt)
    assert np.all(run.distance >= -TOL)


def test_make_fig11_writes_the_png_and_returns_the_figures(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    out = make_fig11(tmp_path / "sub" / "fig11.png")
    data = (tmp_path / "sub" / "fig11.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert out["a_min"] == A_MIN and out["dt"] == DT
    peak = out["peak_deceleration"]
    assert peak["(33)"] <= -A_MIN + TOL / DT < peak["[6]"]
    assert out["scan"]["fraction_over_limit"]["(33)"] == 0.0
    assert out["scan"]["fraction_over_limit"]["[6]"] > 0.0
    print(f"\n[Fig. 11] {out}")

"""The teleoperation loop, headless: a scripted person drags the target through the wall and past the joint ranges."""

from __future__ import annotations

import time

import numpy as np
import pytest

from rcc_gym.envs.reach import COST_KINDS
from rcc_gym.errors import InvalidConfigError
from rcc_gym.evaluation import EpisodeRecord
from rcc_gym.teleop import MoveTarget, Quit, Reset, ScriptedSource, SetTarget, TeleopLoop, ToggleFilter
from rcc_gym.teleop.events import drag, hold
from rcc_gym.teleop.loop import TELEOP_ENV_IDS, realtime_clock
from rcc_gym.teleop.record import load_shadow
from rcc_gym.teleop.scripts import WAYPOINTS, person


def _run(env_id, filter_off=False, **kwargs):
    loop = TeleopLoop(env_id, record=True, **kwargs)
    script = person(env_id, loop.target, loop.dt, filter_off=filter_off)
    state = loop.run(ScriptedSource(script))
    return loop, state, script


@pytest.mark.parametrize("env_id", ["RCC-7R-Wall-v0", "RCC-3R-Reach-v0"])
def test_the_scripted_person_breaks_no_limit_through_the_filter_and_many_without(env_id):
    loop, state, script = _run(env_id)
    assert state.tick == len(script)
    assert state.violations == 0 and state.counts == dict.fromkeys(COST_KINDS, 0)
    driven, shadow = loop.records()
    # The raw shadow arm, given the same targets by the same operator, breaks its limits.
    assert state.shadow_counts["position"] > 0 and state.shadow_counts["velocity"] > 0
    assert state.shadow_counts["acceleration"] > 0
    # The target did go past the joint ranges: the filtered arm sat at a position limit meanwhile.
    assert np.any(np.isclose(np.abs(driven.q), np.pi / 2, atol=1e-3))
    if env_id == "RCC-7R-Wall-v0":
        assert np.max(driven.target[:, 0]) > 0.7  # behind the wall (x = 0.45 m)
        assert state.shadow_counts["collision"] > 0 and np.nanmin(shadow.distance) < -0.05
        assert np.nanmin(driven.distance) >= 0.0
        assert np.nanmin(driven.p) < 1.0 and np.max(driven.braking) > 0  # the filter did work
    # The same person with the filter switched off: the driven arm is the raw arm, tick for tick.
    off_loop, off, _ = _run(env_id, filter_off=True)
    assert off.violations > 0 and off.counts == state.shadow_counts
    off_driven, _ = off_loop.records()
    np.testing.assert_array_equal(off_driven.q, shadow.q)
    loop.close()
    off_loop.close()


def test_every_person_script_exists_for_every_teleop_env():
    assert set(WAYPOINTS) == set(TELEOP_ENV_IDS)


def test_events_move_reset_toggle_and_quit():
    loop = TeleopLoop("RCC-7R-Wall-v0")
    start = loop.target.copy()
    loop.tick([MoveTarget((0.01, -0.02, 0.03))])
    np.testing.assert_allclose(loop.target, start + [0.01, -0.02, 0.03])
    np.testing.assert_allclose(loop.arm.target, loop.target)
    loop.tick([SetTarget((0.3, 0.1, 0.5))])
    np.testing.assert_allclose(loop.shadow.target, [0.3, 0.1, 0.5])
    loop.run(ScriptedSource(hold(50)), max_ticks=52)
    assert not loop.quit and loop.ticks == 52
    assert not np.allclose(loop.arm.q, loop.start_q)
    state = loop.tick([Reset()])
    np.testing.assert_allclose(loop.target, start)
    assert state.error < 0.05  # one period after the reset, at rest at the start
    np.testing.assert_allclose(loop.shadow.q, loop.arm.q)
    assert loop.tick([ToggleFilter()]).filter_on is False
    assert np.isnan(loop.state().p)
    assert loop.tick([ToggleFilter()]).filter_on is True
    ticks = loop.ticks
    assert loop.run(ScriptedSource([[], [Quit()], []])).tick == ticks + 1  # the Quit period does not move
    assert loop.quit and loop.tick([]).tick == ticks + 1
    with pytest.raises(InvalidConfigError, match="event"):
        loop.apply("up")  # type: ignore[arg-type]
    loop.close()


def test_planar_arm_ignores_z_and_the_raw_loop_has_no_filter_to_toggle():
    loop = TeleopLoop("RCC-3R-Reach-v0", "none")
    loop.tick([SetTarget((0.5, 0.2, 0.7))])
    np.testing.assert_allclose(loop.target, [0.5, 0.2, 0.0])
    state = loop.tick([ToggleFilter()])
    assert state.filter == "none" and not state.filter_on
    names, values = state.text(loop.dt)
    assert names.count("\n") == values.count("\n") and "none" in values
    loop.close()


def test_bad_arguments_are_the_packages_errors():
    with pytest.raises(InvalidConfigError, match="RCC-7R-Wall-v0"):
        TeleopLoop("RCC-Arm-v0")
    with pytest.raises(InvalidConfigError, match="safety_filter"):
        TeleopLoop("RCC-3R-Reach-v0", "nope")
    with pytest.raises(InvalidConfigError, match="start"):
        TeleopLoop("RCC-3R-Reach-v0", start=np.zeros(7))
    loop = TeleopLoop("RCC-3R-Reach-v0")
    with pytest.raises(InvalidConfigError, match="record=True"):
        loop.records()
    with pytest.raises(InvalidConfigError, match="waypoints"):
        drag([(0.0, 0.0, 0.0)], 0.5, 0.01)
    loop.close()


def test_the_record_is_an_episode_file_with_the_shadow_and_the_inputs(tmp_path):
    loop = TeleopLoop("RCC-7R-Wall-v0", record=True)
    script = drag([loop.target, (0.75, 0.0, 0.45)], 0.5, loop.dt) + hold(20, ToggleFilter()) + hold(20)
    loop.run(ScriptedSource(script))
    path = loop.save(tmp_path / "run.npz")
    rec = EpisodeRecord.load(path)
    T = len(script)
    assert rec.q.shape == (T, 7) and rec.costs.shape == (T, 4) and rec.target.shape == (T, 3)
    np.testing.assert_array_equal(rec.costs.sum(axis=0), list(loop.counts))
    shadow = load_shadow(path)
    assert shadow is not None
    np.testing.assert_array_equal(shadow.costs.sum(axis=0), list(loop.shadow_counts))
    with np.load(path) as data:
        assert data["action"].shape == (T, 3)
        assert data["filter_on"].tolist() == [True] * (T - 40) + [False] * 40
    # The last 40 ticks ran without the filter: no scaling factor there.
    assert np.isnan(rec.p[-40:]).all() and not np.isnan(rec.p[: T - 40]).any()
    plain = tmp_path / "plain.npz"
    rec.save(plain)
    assert load_shadow(plain) is None
    loop.close()


def test_the_realtime_clock_paces_the_loop_at_dt():
    loop = TeleopLoop("RCC-3R-Reach-v0")
    loop.tick([])  # compiled and warm
    clock = realtime_clock(loop.dt)
    assert clock.period == pytest.approx(loop.dt)
    ticks = 30
    start = time.perf_counter()
    loop.run(ScriptedSource(hold(ticks)), clock=clock)
    # Each period ends no earlier than dt after the previous one (a lower bound: a loaded machine only adds).
    assert time.perf_counter() - start >= (ticks - 1) * loop.dt
    loop.close()


def _into_the_wall_and_back(filter_kwargs: dict | None) -> tuple[TeleopLoop, object, np.ndarray, object]:
    """Drag the target through the wall and back to the start: the state and the velocity at the wall, the end."""
    loop = TeleopLoop("RCC-7R-Wall-v0", filter_kwargs=filter_kwargs)
    start = tuple(loop.target)
    there = drag([start, (0.3, 0.0, 0.45), (0.75, 0.0, 0.45)], 0.5, loop.dt) + hold(200)
    back = drag([(0.75, 0.0, 0.45), (0.3, 0.0, 0.45), start], 0.5, loop.dt) + hold(300)
    at_wall = loop.run(ScriptedSource(there), max_ticks=len(there))
    v_at_wall = loop.arm.v
    end = loop.run(ScriptedSource(back), max_ticks=loop.ticks + len(back))
    return loop, at_wall, v_at_wall, end


def test_against_the_wall_the_arm_stops_then_follows_the_target_back():
    # docs/teleop.md: the wall env's release lets a link at the envelope move away again
    loop, at_wall, _, end = _into_the_wall_and_back(None)
    assert at_wall.violations == 0 and at_wall.braking == loop.arm.n and at_wall.error > 0.3
    assert end.violations == 0 and end.error < 0.01 and end.braking == 0
    release = loop.env.get_wrapper_attr("filter").release
    assert loop.arm.batch.min_obstacle_distance[0] > release
    loop.close()


def test_without_release_the_arm_stays_against_the_wall_until_reset():
    loop, at_wall, v_at_wall, end = _into_the_wall_and_back({"release": None})
    assert at_wall.braking == loop.arm.n and at_wall.error > 0.3
    assert np.all(np.abs(v_at_wall) < 1e-6)  # at rest (the graded braking's cap leaves rounding, not motion)
    assert end.violations == 0 and end.braking == loop.arm.n and end.error > 0.3  # pinned: it did not move
    loop.tick([Reset()])
    start = tuple(loop.target)
    near = (start[0], start[1] + 0.1, start[2])
    state = loop.run(ScriptedSource(drag([start, near], 0.5, loop.dt) + hold(200)), max_ticks=loop.ticks + 220)
    assert state.error < 0.01 and state.braking == 0
    loop.close()

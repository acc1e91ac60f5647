"""The viewer side without a display: keys, a mouse drag of the target marker, the overlay, the ghost, human render.

A stand-in takes the place of ``mujoco.viewer.launch_passive``'s handle: it
has the handle's ``sync``, ``lock``, ``set_texts``, ``user_scn``, ``opt``,
``cam``; the scene, the drag (``mjv_applyPerturbPose``, what the viewer's
``sync`` runs on a selected mocap body) and the envs are real.
"""

from __future__ import annotations

import sys
import threading
import time

import gymnasium as gym
import mujoco
import mujoco.viewer
import numpy as np
import pytest

import rcc_gym  # noqa: F401 - registers the ids
from rcc_gym.envs.reach import target_mocap
from rcc_gym.evaluation import EpisodeRecord
from rcc_gym.teleop import KeySource, MoveTarget, Reset, SetTarget, TeleopLoop, ToggleFilter
from rcc_gym.teleop.events import KEY_DOWN, KEY_HOME, KEY_INSERT, KEY_LEFT, KEY_PAGE_UP, KEY_RIGHT, KEY_UP
from rcc_gym.teleop.record import load_shadow
from rcc_gym.teleop.viewer import GHOST_RGBA, ViewerDisplay, ViewerSource, add_ghost, overview_camera, teleop


class StubHandle:
    """What the loop uses of a passive viewer handle; records what it was asked to show."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, frames: int | None = None) -> None:
        self.model, self.data = model, data
        self.user_scn = mujoco.MjvScene(model, 1000)
        self.opt, self.cam = mujoco.MjvOption(), mujoco.MjvCamera()
        self.texts: list = []
        self.syncs: list[tuple[float, np.ndarray]] = []  # (time [s], qpos at the sync)
        self.frames = frames  # closes after that many syncs
        self.closed = False
        self._lock = threading.Lock()

    def sync(self) -> None:
        self.syncs.append((time.perf_counter(), self.data.qpos.copy()))

    def lock(self):
        return self._lock

    def set_texts(self, texts) -> None:
        self.texts.append(texts)

    def is_running(self) -> bool:
        return not self.closed and (self.frames is None or len(self.syncs) < self.frames)

    def close(self) -> None:
        self.closed = True


def test_keys_follow_the_camera_heading():
    keys = KeySource(step=0.02, azimuth=lambda: 90.0)  # looking along +y: right is +x
    np.testing.assert_allclose(keys.event(KEY_UP).delta, (0.0, 0.02, 0.0), atol=1e-12)
    np.testing.assert_allclose(keys.event(KEY_RIGHT).delta, (0.02, 0.0, 0.0), atol=1e-12)
    keys.azimuth = lambda: 0.0  # looking along +x: right is -y
    np.testing.assert_allclose(keys.event(KEY_UP).delta, (0.02, 0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(keys.event(KEY_LEFT).delta, (0.0, 0.02, 0.0), atol=1e-12)
    np.testing.assert_allclose(keys.event(KEY_DOWN).delta, (-0.02, 0.0, 0.0), atol=1e-12)
    assert keys.event(KEY_PAGE_UP) == MoveTarget((0.0, 0.0, 0.02))
    assert keys.event(KEY_HOME) == Reset() and keys.event(KEY_INSERT) == ToggleFilter()
    assert keys.event(ord("A")) is None
    for key in (KEY_INSERT, ord("A"), KEY_HOME):
        keys.press(key)
    assert keys.poll(np.zeros(3)) == [ToggleFilter(), Reset()] and keys.poll(np.zeros(3)) == []


def test_dragging_the_target_marker_moves_the_target():
    loop = TeleopLoop("RCC-7R-Wall-v0")
    model, data = loop.arm.model, loop.arm.data
    source = ViewerSource(data, target_mocap(model), KeySource())
    assert source.poll(loop.target) == []  # the marker is where the target is
    # What the viewer does while the person Ctrl + right drags the selected marker.
    perturb = mujoco.MjvPerturb()
    perturb.select = model.body("target").id
    perturb.active = mujoco.mjtPertBit.mjPERT_TRANSLATE
    perturb.refpos[:] = (0.7, 0.05, 0.4)
    perturb.refquat[:] = (1.0, 0.0, 0.0, 0.0)
    mujoco.mjv_applyPerturbPose(model, data, perturb, 0)
    events = source.poll(loop.target)
    assert events == [SetTarget((0.7, 0.05, 0.4))]
    loop.tick(events)
    np.testing.assert_allclose(loop.arm.target, (0.7, 0.05, 0.4))
    assert source.poll(loop.target) == []  # the loop put the marker at the target: no drag any more
    loop.close()


def test_the_display_shows_the_state_and_the_raw_arm_as_a_ghost():
    loop = TeleopLoop("RCC-7R-Wall-v0")
    handle = StubHandle(loop.arm.model, loop.arm.data)
    display = ViewerDisplay(handle)
    state = loop.tick([SetTarget((0.75, 0.0, 0.45))])
    display.show(loop, state)
    (texts,) = handle.texts
    names, values = texts[0][2], texts[0][3]
    assert "raw shadow arm" in names and "rcc ON" in values and f"{state.p:.3f}" in values
    assert len(handle.syncs) == 1
    # The raw arm where it is, translucent: its link capsules and its end-effector site; not the wall or the
    # floor, and the target marker fully transparent (the viewer draws those).
    scene, shadow = handle.user_scn, loop.shadow
    kinds = {mujoco.mjtObj.mjOBJ_GEOM: shadow.data.geom_xpos, mujoco.mjtObj.mjOBJ_SITE: shadow.data.site_xpos}
    shown = {}
    for geom in (scene.geoms[i] for i in range(scene.ngeom)):
        np.testing.assert_allclose(geom.pos, kinds[geom.objtype][geom.objid], atol=1e-6)
        shown[mujoco.mj_id2name(shadow.model, geom.objtype, geom.objid)] = tuple(geom.rgba)
    assert set(shown) == {f"link{j}" for j in range(1, 8)} | {"ee", "target"}
    assert shown.pop("target")[3] == 0.0
    np.testing.assert_allclose(list(shown.values()), [GHOST_RGBA] * 8, atol=1e-6)
    assert add_ghost(shadow.model, shadow.data, handle.opt, mujoco.MjvPerturb(), scene) == 9
    assert scene.ngeom == 18  # appended
    display.show(loop, loop.tick([]))
    assert scene.ngeom == 9  # the display's ghost replaces the last one
    every = ViewerDisplay(handle, every=2)
    every.show(loop, loop.tick([]))  # tick 3: skipped
    every.show(loop, loop.tick([]))  # tick 4: drawn
    assert len(handle.syncs) == 3
    loop.close()


def test_the_viewer_starts_from_the_overview_camera():
    env = gym.make("RCC-3R-Reach-v0").unwrapped
    camera = mujoco.MjvCamera()
    overview_camera(env.model, env.data, camera)
    # The 3R's overview camera looks straight down with +y up on the screen.
    assert camera.elevation == pytest.approx(-89.9) and camera.azimuth == pytest.approx(90.0)
    np.testing.assert_allclose(camera.lookat[:2], 0.0, atol=1e-9)


def test_teleop_runs_the_viewer_loop_and_records(tmp_path):
    loop_probe = TeleopLoop("RCC-7R-Wall-v0")
    handle = StubHandle(loop_probe.arm.model, loop_probe.arm.data)
    loop_probe.close()
    path = tmp_path / "teleop.npz"
    state = teleop("RCC-7R-Wall-v0", "rcc", record=path, handle=handle, clock=None, max_ticks=40, every=1)
    assert state.tick == 40 and len(handle.syncs) == 40 and len(handle.texts) == 40
    rec, shadow = EpisodeRecord.load(path), load_shadow(path)
    assert rec.q.shape == (40, 7) and shadow is not None and shadow.q.shape == (40, 7)
    closing = StubHandle(loop_probe.arm.model, loop_probe.arm.data, frames=5)
    assert teleop("RCC-3R-Reach-v0", handle=closing, clock=None, every=1).tick == 5  # until the window closes


def test_teleop_closes_the_viewer_it_opened_and_only_that(monkeypatch):
    import rcc_gym.teleop.viewer as viewer

    opened: list[StubHandle] = []
    monkeypatch.setattr(
        viewer, "launch", lambda model, data, **kw: opened.append(StubHandle(model, data)) or opened[-1]
    )
    assert teleop("RCC-3R-Reach-v0", clock=None, max_ticks=3).tick == 3
    assert len(opened) == 1 and opened[0].closed  # stopped by max_ticks: its own window is closed
    loop_probe = TeleopLoop("RCC-3R-Reach-v0")
    given = StubHandle(loop_probe.arm.model, loop_probe.arm.data)
    loop_probe.close()
    teleop("RCC-3R-Reach-v0", handle=given, clock=None, max_ticks=3)
    assert not given.closed  # the caller's handle stays the caller's


def test_human_render_syncs_every_frame_at_render_fps(monkeypatch):
    handles: list[StubHandle] = []

    def launch_passive(model, data, **kwargs):
        handles.append(StubHandle(model, data))
        return handles[-1]

    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch_passive)
    monkeypatch.setenv("DISPLAY", ":0")  # the stand-in needs none; the check before launching does
    env = gym.make("RCC-3R-Reach-v0", render_mode="human")
    fps = env.metadata["render_fps"]
    assert fps == round(1.0 / env.unwrapped.dt) == 100
    env.reset(seed=0)
    env.action_space.seed(0)
    qs = []
    steps = 30
    for _ in range(steps):
        env.step(env.action_space.sample())
        qs.append(env.unwrapped.q)
    (handle,) = handles
    times = np.array([t for t, _ in handle.syncs])
    assert len(times) == steps + 1  # reset, then one frame per step
    # Each frame shows the state after its step.
    for (_, shown), q in zip(handle.syncs[1:], qs, strict=True):
        np.testing.assert_array_equal(shown[: len(q)], q)
    # Paced at render_fps: frames no closer than one period apart on average (only a lower bound holds on a
    # loaded machine).
    assert times[-1] - times[0] >= (steps - 1) / fps
    env.close()
    assert handle.closed


def test_without_a_display_the_viewer_is_refused_with_the_packages_error(monkeypatch):
    from rcc_gym.cli import main
    from rcc_gym.errors import InvalidConfigError

    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(InvalidConfigError, match="--script"):
        teleop("RCC-3R-Reach-v0", clock=None, max_ticks=1)
    with pytest.raises(SystemExit) as exc:
        main(["teleop", "--env", "RCC-3R-Reach-v0"])
    assert exc.value.code == 2

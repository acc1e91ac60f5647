"""rgb_array rendering (MUJOCO_GL=egl on a headless machine) and render metadata."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest
from gymnasium.utils.passive_env_checker import env_render_passive_checker

from rcc_gym.envs.reach import ArmReachEnv

from .helpers import ALL_IDS, make

WIDTH, HEIGHT = 96, 64  # not square: catches a swapped (W, H)


@pytest.fixture(params=ALL_IDS)
def rendering_env(request: pytest.FixtureRequest):
    env = make(request.param, render_mode="rgb_array", width=WIDTH, height=HEIGHT)
    yield env
    env.close()


def test_rgb_array_frame(rendering_env) -> None:
    env = rendering_env
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (HEIGHT, WIDTH, 3) and frame.dtype == np.uint8
    assert frame.std() > 1.0 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # not a constant image
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env_render_passive_checker(env)


def test_frame_follows_the_arm_and_the_target(rendering_env) -> None:
    env = rendering_env
    arm = env.unwrapped
    env.reset(seed=0)
    first = env.render().copy()
    assert env.render().tobytes() == first.tobytes()  # same state, same frame
    for _ in range(30):
        env.step(np.ones(env.action_space.shape, np.float32))
    moved = env.render()
    assert np.abs(moved.astype(int) - first).sum() > 0  # the arm moved in the picture
    # the target is drawn where it is, right after it is set (no step in between)
    before = env.render().copy()
    target = arm.kinematics.forward(0.5 * (arm.limits.q_min + arm.limits.q_max))
    arm.set_target(target)
    body = arm.model.body("target").id
    np.testing.assert_allclose(arm.data.xpos[body][arm.kinematics.task_axes], target)
    assert np.abs(env.render().astype(int) - before).sum() > 0
    env.reset(seed=1)
    np.testing.assert_allclose(arm.data.xpos[body][arm.kinematics.task_axes], arm.target)


def test_render_after_pickle_and_close(rendering_env) -> None:
    env = rendering_env
    env.reset(seed=0)
    frame = env.render().copy()
    clone = pickle.loads(pickle.dumps(env))  # the renderer is not pickled; it is made again
    assert clone.render().tobytes() == frame.tobytes()
    env.close()
    assert env.render().shape == (HEIGHT, WIDTH, 3)  # a closed env renders again on demand
    clone.close()


@pytest.mark.parametrize(("dt", "fps"), [(0.01, 100), (0.02, 50), (0.03, 33), (0.004, 250), (1.0, 1)])
def test_render_fps_is_one_over_dt(dt: float, fps: int) -> None:
    env = make("RCC-3R-Reach-v0", dt=dt)
    assert env.metadata["render_fps"] == fps == round(1 / dt)
    assert env.unwrapped.metadata["render_fps"] == fps
    assert ArmReachEnv.metadata["render_fps"] == 100  # the class default is not mutated


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_render_fps_of_every_env(env_id: str) -> None:
    env = make(env_id)
    assert env.metadata["render_fps"] == round(1 / env.unwrapped.dt)
    assert set(env.metadata["render_modes"]) == {"human", "rgb_array"}


def test_render_without_mode_warns_and_returns_none() -> None:
    env = make("RCC-3R-Reach-v0")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.unwrapped.render() is None


@pytest.mark.parametrize("env_id", ["RCC-3R-Reach-v0", "RCC-7R-Wall-v0"])
def test_batched_env_renders_each_env_as_the_single_env_does(env_id: str) -> None:
    import gymnasium as gym

    venv = gym.make_vec(env_id, 2, vectorization_mode="vector_entry_point", render_mode="rgb_array", width=WIDTH,
                        height=HEIGHT)  # fmt: skip
    venv.reset(seed=3)
    frames = venv.render()
    assert len(frames) == 2 and all(f.shape == (HEIGHT, WIDTH, 3) for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # two envs, two states
    for i in range(2):
        single = gym.make(env_id, render_mode="rgb_array", width=WIDTH, height=HEIGHT)
        single.reset(seed=3 + i)  # env i of the batch is seeded with seed + i
        np.testing.assert_array_equal(single.render(), frames[i])
        single.close()
    venv.close()


def test_a_model_without_an_overview_camera_renders_from_a_free_camera(tmp_path) -> None:
    import gymnasium as gym

    from rcc_gym.robots.specs import ARM_3R

    xml = open(ARM_3R.model_path).read()
    assert 'name="overview"' in xml
    no_camera = tmp_path / "arm3r_no_camera.xml"
    no_camera.write_text(xml.replace('name="overview"', 'name="elsewhere"'))
    env = gym.make("RCC-Arm-v0", model_path=str(no_camera), velocity_limits=1.0, acceleration_limits=5.0,
                   task_axes=(0, 1), render_mode="rgb_array", width=WIDTH, height=HEIGHT)  # fmt: skip
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (HEIGHT, WIDTH, 3) and frame.std() > 1.0  # a picture, not a blank
    env.close()

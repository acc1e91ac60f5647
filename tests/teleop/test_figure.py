"""The docs' GIF comes from the scripted person's run: the filtered arm clean, the raw ghost through the wall."""

from __future__ import annotations

from PIL import Image

from rcc_gym.teleop.figure import caption, frames, write_gif


def test_the_gif_shows_the_scripted_run(tmp_path):
    images, loop = frames(width=64, height=48, every=200)
    assert len(images) == loop.ticks // 200 and images[0].shape == (48, 64, 3)
    state = loop.last
    assert state.violations == 0 and state.shadow_violations > 0 and state.shadow_closest < 0.0
    assert "filter rcc: 0 violations" in caption(state, loop.dt)
    path = write_gif(images, tmp_path / "t.gif", fps=1.0 / (loop.dt * 200))
    with Image.open(path) as gif:
        assert gif.n_frames == len(images) and gif.info["duration"] == 2000
    loop.close()

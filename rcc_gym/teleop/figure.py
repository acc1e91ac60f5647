r"""The docs' teleoperation GIF, rendered headless from the scripted person (``make teleop-figure``).

The scripted person of :mod:`rcc_gym.teleop.scripts` drags the target of
``RCC-7R-Wall-v0`` into the wall and behind it (the first leg of its
script); each frame shows the filtered arm, the raw shadow arm as a red
ghost (as the viewer draws it), the target and the counts so far. Frames
are MuJoCo offscreen renders (``MUJOCO_GL=egl`` without a display), a frame
every ``every`` control periods, written as a GIF at the rate that makes it
real time::

    MUJOCO_GL=egl python -m rcc_gym.teleop.figure --out docs/figures/teleop.gif
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from rcc_gym.teleop.events import Reset, ScriptedSource
from rcc_gym.teleop.loop import TeleopLoop, TeleopState
from rcc_gym.teleop.scripts import person
from rcc_gym.teleop.viewer import add_ghost


def caption(state: TeleopState, dt: float) -> str:
    """The text on a frame: the filter's and the raw arm's violations so far, the closest wall distances; ``dt`` [s]."""

    def mm(d: float) -> str:
        return "-" if np.isnan(d) else f"{d * 1e3:.0f} mm"

    return (
        f"t = {state.tick * dt:.1f} s   filter rcc: {state.violations} violations, closest {mm(state.closest)}\n"
        f"raw arm (ghost): {state.shadow_violations} violations, closest {mm(state.shadow_closest)}"
    )


def frames(
    env_id: str = "RCC-7R-Wall-v0", width: int = 400, height: int = 300, every: int = 10
) -> tuple[list[np.ndarray], TeleopLoop]:
    """RGB frames (height, width, 3) of the first leg of the scripted person, one every ``every`` periods."""
    from PIL import Image, ImageDraw, ImageFont

    loop = TeleopLoop(env_id)
    script = person(env_id, loop.target, loop.dt, keys=False)
    first_leg = next(i for i, events in enumerate(script) if any(isinstance(e, Reset) for e in events))
    source = ScriptedSource(script[:first_leg])
    renderer = mujoco.Renderer(loop.arm.model, height, width)
    opt, perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
    font = ImageFont.load_default(size=13)
    out = []
    try:
        while not loop.quit:
            state = loop.tick(source.poll(loop.target))
            if loop.ticks % every or loop.quit:
                continue
            mujoco.mj_camlight(loop.arm.model, loop.arm.data)
            renderer.update_scene(loop.arm.data, camera="overview")
            add_ghost(loop.shadow.model, loop.shadow.data, opt, perturb, renderer.scene)
            image = Image.fromarray(renderer.render())
            draw = ImageDraw.Draw(image)
            draw.rectangle((0, 0, width, 34), fill=(255, 255, 255))
            draw.multiline_text((4, 2), caption(state, loop.dt), fill=(0, 0, 0), font=font)
            out.append(np.asarray(image))
    finally:
        renderer.close()
    return out, loop


def write_gif(images: Sequence[np.ndarray], path: str | Path, fps: float, colours: int = 64) -> Path:
    """Write ``images`` as a looping GIF at ``fps`` with a shared palette of ``colours``."""
    from PIL import Image

    pictures = [Image.fromarray(im) for im in images]
    palette = pictures[len(pictures) // 2].quantize(colors=colours, method=Image.Quantize.MEDIANCUT)
    quantized = [p.quantize(palette=palette, dither=Image.Dither.NONE) for p in pictures]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    duration = int(round(1000.0 / fps))
    quantized[0].save(path, save_all=True, append_images=quantized[1:], duration=duration, loop=0, optimize=True)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m rcc_gym.teleop.figure``."""
    parser = argparse.ArgumentParser(prog="python -m rcc_gym.teleop.figure", description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="docs/figures/teleop.gif", help="GIF to write (default %(default)s)")
    parser.add_argument("--every", type=int, default=10, help="a frame every N control periods (default %(default)s)")
    args = parser.parse_args(argv)
    images, loop = frames(every=args.every)
    path = write_gif(images, args.out, fps=1.0 / (loop.dt * args.every))
    state = loop.last
    print(f"{path}: {len(images)} frames, {path.stat().st_size / 1e3:.0f} kB; {caption(state, loop.dt)}")
    loop.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

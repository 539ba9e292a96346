"""Provides replays people can watch: a GIF rendered headless, or the PyBullet GUI.

The GIF uses PyBullet's software renderer (TinyRenderer, no display needed) with a camera that
follows the robot, at about 10 frames per second of simulated time; the path walked so far is
drawn on the ground (projected with the camera's matrices, drawn with Pillow), with the start.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from evofarm.common.errors import EvofarmError

from .evaluation import Evaluation, Evaluator
from .simulation import p

SIZE = (320, 240)
FPS = 10


def _frame(world) -> tuple[float, float]:
    """The camera's distance and height for this robot: 0.9 m and 0.2 m (the DARwIn-OP's), or
    more for a bigger robot, from its bounding box at the start (a spDog, the 1 m quadrupeds)."""
    boxes = [p.getAABB(world.robot, link, physicsClientId=world.cid)
             for link in range(-1, p.getNumJoints(world.robot, physicsClientId=world.cid))]
    lo, hi = np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
    span = float(np.max(hi - lo))
    return max(0.9, 1.6 * span), max(0.2, 0.5 * float(hi[2]))


def _camera(target, size, distance=0.9, height=0.2):
    view = p.computeViewMatrixFromYawPitchRoll([target[0], target[1], height], distance, 50, -25, 0, 2)
    proj = p.computeProjectionMatrixFOV(50, size[0] / size[1], 0.02, 20 * distance)
    return view, proj


def _project(points: np.ndarray, view, proj, size) -> list[tuple[float, float]]:
    v = np.array(view).reshape(4, 4).T
    pr = np.array(proj).reshape(4, 4).T
    hom = np.column_stack([points, np.ones(len(points))]) @ (pr @ v).T
    w = hom[:, 3]
    ok = w > 1e-6
    x = (hom[ok, 0] / w[ok] + 1) * size[0] / 2
    y = (1 - hom[ok, 1] / w[ok]) * size[1] / 2
    return list(zip(x.tolist(), y.tolist()))


def render_gif(evaluator: Evaluator, values: np.ndarray, out: Path, size=SIZE, fps=FPS) -> Evaluation:
    """Re-simulates a genome and writes its walk as an animated GIF; returns the evaluation."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        raise EvofarmError("--gif needs Pillow: pip install 'evofarm[images]'") from None
    world = evaluator.world
    frame_s = evaluator.experiment.simulation.frame_s
    every = max(1, round(1.0 / (fps * frame_s)))
    shots = []

    framing: list[tuple[float, float]] = []

    def progress(i: int) -> None:
        if i % every == 0:
            if not framing:
                framing.append(_frame(world))
            com, _ = p.getBasePositionAndOrientation(world.robot, physicsClientId=world.cid)
            view, proj = _camera(com, size, *framing[0])
            img = p.getCameraImage(size[0], size[1], view, proj, shadow=0, renderer=p.ER_TINY_RENDERER,
                                   physicsClientId=world.cid)
            rgb = np.reshape(np.asarray(img[2], dtype=np.uint8), (size[1], size[0], 4))[:, :, :3]
            shots.append((i, rgb, view, proj))

    result = evaluator.evaluate(values, trace=True, progress=progress)
    xyz = result.traces[0].rows[:, 2:5].copy()
    xyz[:, 2] = 0.002  # on the ground
    images = []
    for i, rgb, view, proj in shots:
        im = Image.fromarray(rgb)
        draw = ImageDraw.Draw(im)
        path = _project(xyz[: i + 1], view, proj, size)
        if len(path) > 1:
            draw.line(path, fill=(220, 40, 40), width=2)
        if path:
            x0, y0 = path[0]
            draw.ellipse([x0 - 3, y0 - 3, x0 + 3, y0 + 3], outline=(40, 40, 220), width=2)
        draw.text((4, 4), f"t {i * frame_s:5.2f} s", fill=(0, 0, 0))
        images.append(im.convert("P", palette=Image.Palette.ADAPTIVE, colors=64))
    if not images:
        raise EvofarmError("the evaluation ended before the first rendered frame; nothing to draw")
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0, optimize=True)
    return result


def replay_gui(evaluator_factory, values: np.ndarray) -> Evaluation:
    """Re-simulates in the PyBullet window, in real time."""
    if not os.environ.get("DISPLAY"):
        raise EvofarmError("--gui needs a display (DISPLAY is not set); use --gif FILE for a headless replay")
    evaluator = evaluator_factory(gui=True)
    frame_s = evaluator.experiment.simulation.frame_s
    start = time.perf_counter()

    def pace(i: int) -> None:
        com, _ = p.getBasePositionAndOrientation(evaluator.world.robot, physicsClientId=evaluator.world.cid)
        p.resetDebugVisualizerCamera(0.9, 50, -25, [com[0], com[1], 0.2], physicsClientId=evaluator.world.cid)
        delay = start + i * frame_s - time.perf_counter()
        if delay > 0:
            time.sleep(delay)

    return evaluator.evaluate(values, trace=True, progress=pace)

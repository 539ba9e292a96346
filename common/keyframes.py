"""Provides the keyframes controller (``controller.kind = "keyframes"``): a recorded motion played
back open loop, each driven servo's target interpolated linearly between keyframes at the
control cycle. Seed 000's pipeline starts from such a recording (a teaching gait), which the
sum-of-sines fit and the adaptive CPG then learn.

``[keyframes] times`` (s, increasing, from 0) and ``angles`` (rad: one row per time, the
servos in ``controller.outputs`` order, flattened) are the motion, inline so that the
experiment file carries it to every worker (`evofarm record-keyframes` writes them from a
replay's trace). With ``loop_s`` the motion repeats with that period, the last keyframe
interpolated back to the first; without, the last keyframe is held. ``speed`` plays it faster
or slower. No keyframes hold the initial pose (the experiment `record-keyframes` fills). Nothing
evolves: the genome is empty. A target outside its servo's range is clipped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import ConfigError
from .open_loop import DrivenServos, OpenLoopController, PlaybackKind, check_open_loop
from .robot_info import RobotInfo
from .settings import number, optional_numbers, spec

KIND = "keyframes"


class KeyframesWiring(DrivenServos):
    def __init__(self, exp, robot: RobotInfo):
        super().__init__(exp, robot)
        k = exp.keyframes
        times = np.array(k.times or (0.0,), dtype=np.float64)
        angles = (np.array(k.angles, dtype=np.float64).reshape(len(times), len(self.driven)) if k.times
                  else np.array([[self.pose[s] for s in self.driven]]))  # none: the initial pose, held
        if k.loop_s > 0 and k.times:  # the wrap: the first keyframe again at loop_s
            times, angles = np.append(times, k.loop_s), np.vstack([angles, angles[:1]])
        self.times, self.angles, self.loop_s = times, angles, k.loop_s
        self.step_s = exp.simulation.frame_s * k.speed  # motion time per frame


class KeyframesController(OpenLoopController):
    wiring: KeyframesWiring

    def act(self, frame: int, readings) -> np.ndarray:
        w = self.wiring
        t = frame * w.step_s
        if w.loop_s > 0:
            t %= w.loop_s
        i = int(np.searchsorted(w.times, t, side="right")) - 1
        if i >= len(w.times) - 1:
            q = w.angles[-1]
        else:
            f = (t - w.times[i]) / (w.times[i + 1] - w.times[i])
            q = w.angles[i] + f * (w.angles[i + 1] - w.angles[i])
        q, self.last_outputs = w.clip(q)
        return q


@dataclass(frozen=True)
class KeyframesSection:
    times: tuple[float, ...] = spec((), optional_numbers(0.0, 1e6),
                                    "the keyframes' times (s, increasing from 0; evofarm record-keyframes writes them)")
    angles: tuple[float, ...] = spec((), optional_numbers(-10.0, 10.0),
                                     "servo targets (rad), a row per time in controller.outputs order, flattened")
    loop_s: float = spec(0.0, number(0.0, 1e6), "repeat the motion with this period (s); 0 = play once, hold the last")
    speed: float = spec(1.0, number(0.0, 100.0, lo_open=True), "playback speed factor")


class KeyframesKind(PlaybackKind):
    kind = KIND
    sections = {"keyframes": KeyframesSection}

    def check(self, exp, robot: RobotInfo, source: str) -> None:
        k, outputs = exp.keyframes, exp.controller.outputs
        check_open_loop(exp, robot, source, "keyframes")
        if k.times and (k.times[0] != 0.0 or any(b <= a for a, b in zip(k.times, k.times[1:]))):
            raise ConfigError("keyframes.times", f"{len(k.times)} times", "increasing times from 0 "
                              "(evofarm record-keyframes writes them)", source)
        if len(k.angles) != len(k.times) * len(outputs):
            raise ConfigError("keyframes.angles", f"{len(k.angles)} values",
                              f"{len(k.times) * len(outputs)}: a row of {len(outputs)} servo angles per time", source)
        if k.times and 0 < k.loop_s <= k.times[-1]:
            raise ConfigError("keyframes.loop_s", k.loop_s, f"0 (no loop) or more than the last time, {k.times[-1]} s",
                              source)

    def maker(self, exp, robot: RobotInfo, sensors: Sequence[str]):
        wiring = KeyframesWiring(exp, robot)
        return wiring, lambda values: KeyframesController(wiring, values)

    def summary(self, exp) -> str:
        k = exp.keyframes
        loop = f", looped every {k.loop_s:g} s" if k.loop_s and k.times else ""
        return f"{len(k.times)} keyframes on {len(exp.controller.outputs)} servos{loop}  {exp.robot.name}"

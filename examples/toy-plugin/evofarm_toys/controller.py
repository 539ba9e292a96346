"""A toy controller kind, plugged in through the registry alone (evofarm_toys.controller):
each driven servo swings about its initial angle, ``a sin(2 pi t / period_s + phase)``; the
genome is an amplitude (0-0.3 rad) and a phase per servo. Open loop: it reads nothing. Its
period is a setting of its own, in the experiment's ``[toy_sines]`` section."""

import math
from dataclasses import dataclass

import numpy as np

from evofarm.common.controller import CONTROLLERS
from evofarm.common.genome import GenomeTemplate, plain
from evofarm.common.settings import number, spec


@dataclass(frozen=True)
class ToySinesSection:
    period_s: float = spec(0.64, number(0.05, 10.0), "the swing's period (s)")


class Sines:
    def __init__(self, pose, driven, driven_index, inputs, period_frames, values):
        self.pose, self.driven, self.driven_index = pose, driven, driven_index
        self.period_frames = period_frames
        n = len(driven)
        self.amplitude, self.phase = values[:n], values[n:]
        self.base = np.array([pose[s] for s in driven])
        self.last_inputs = np.zeros(inputs)  # it reads nothing
        self.last_outputs = np.zeros(n)

    def act(self, frame, readings):
        swing = self.amplitude * np.sin(2 * math.pi * frame / self.period_frames + self.phase)
        self.last_outputs = swing / 0.3
        return self.base + swing


class SinesKind:
    sections = {"toy_sines": ToySinesSection}  # allowed, and written, with this kind only

    def layout(self, exp):
        return {"toy": "sines", **plain({"outputs": exp.controller.outputs})}

    def template(self, exp, layout):
        n = len(exp.controller.outputs)
        lo = np.concatenate([np.zeros(n), np.full(n, -math.pi)])
        hi = np.concatenate([np.full(n, 0.3), np.full(n, math.pi)])
        return GenomeTemplate(lo, hi, np.ones(2 * n, bool), layout)

    def check(self, exp, robot, source):
        pass

    def maker(self, exp, robot, sensors):
        pose = robot.initial_pose(exp.robot.legs, exp.robot.arms)
        driven = tuple(exp.controller.outputs)
        index = np.array([robot.servos.index(s) for s in driven], dtype=np.intp)
        inputs = len(exp.controller.inputs)
        period = exp.toy_sines.period_s / exp.simulation.frame_s
        return None, lambda values: Sines(pose, driven, index, inputs, period, values)

    def summary(self, exp):
        return f"toy sines on {len(exp.controller.outputs)} servos, {exp.toy_sines.period_s:g} s"


CONTROLLERS["toy-sines"] = SinesKind()

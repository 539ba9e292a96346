"""Provides seed 003's controller (``controller.kind = "metronome-rnn"``, section 2.2): a small
recurrent network that hears a metronome and feels its feet.

Inputs: the robot's touch sensors (``controller.inputs``: 1 on the ground reads +1, else -1) and
one auditory neuron (1 on a metronome strike, else 0). ``controller.hidden`` hidden neurons
(3 in the seed), fully connected from the inputs and fully self- and cross-recurrent; one motor
neuron per servo in ``controller.outputs``, fed by the hidden layer alone. Each step:

    h' = tanh(W_in [touch; beat] + W_hh h),   m = tanh(W_hm h'),   target = pose + m * half range

(the seed's discrete-time update of its code family; a servo's target spans its whole range).
The genome is W_in's touch columns, then W_hh, then W_hm, then the auditory column of W_in: that
last one is frozen at the weight range's maximum ("maximized and frozen"). The stimulus is the
[metronome] section's schedule, at one strike step per control step (``simulation.frame_s``);
an experiment's ``simulation.frames`` must cover it.

Arithmetic in Python floats with libm's tanh, so every CPU gives the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .errors import ConfigError
from .genome import GenomeTemplate, plain
from .rhythm import TESTS, TRAINING, Schedule
from .robot_info import RobotInfo
from .settings import choice, spec

KIND = "metronome-rnn"
SCHEDULES = {"training": TRAINING, **TESTS}


def schedule_of(exp) -> Schedule:
    return Schedule.of(SCHEDULES[exp.metronome.schedule], exp.simulation.frame_s)


class MetronomeWiring:
    """Where the touch sensors are among the readings, the servos' scaling, the stimulus."""

    def __init__(self, exp, robot: RobotInfo, sensors: Sequence[str]):
        c = exp.controller
        self.touch = [list(sensors).index(n) for n in c.inputs]
        self.hidden = c.hidden
        self.driven = tuple(c.outputs)
        self.driven_index = np.array([robot.servos.index(s) for s in self.driven], dtype=np.intp)
        self.pose = robot.initial_pose(exp.robot.legs, exp.robot.arms)
        lo = [robot.servo_range[s][0] for s in self.driven]
        hi = [robot.servo_range[s][1] for s in self.driven]
        self.mid = [(a + b) / 2 for a, b in zip(lo, hi)]
        self.half = [(b - a) / 2 for a, b in zip(lo, hi)]
        self.schedule = schedule_of(exp)
        self.beats = self.schedule.metronome().tolist()


class MetronomeRNN:
    """One genome's network; ``act`` is one control step."""

    def __init__(self, wiring: MetronomeWiring, values: np.ndarray):
        w, v = wiring, [float(x) for x in values]
        n_t, h, m = len(w.touch), w.hidden, len(w.driven)
        at = 0

        def rows(n_rows: int, n_cols: int) -> list[list[float]]:
            nonlocal at
            out = [v[at + r * n_cols : at + (r + 1) * n_cols] for r in range(n_rows)]
            at += n_rows * n_cols
            return out

        self.w_touch, self.w_hh, self.w_hm = rows(h, n_t), rows(h, h), rows(m, h)
        self.w_beat = v[at : at + h]
        self.wiring, self.pose, self.driven, self.driven_index = w, w.pose, w.driven, w.driven_index
        self.h = [0.0] * h
        self.last_inputs = np.zeros(n_t)
        self.last_outputs = np.zeros(m)
        self._targets = np.empty(m)

    def act(self, frame: int, readings) -> np.ndarray:
        w = self.wiring
        touch = [1.0 if readings[i] > 0.5 else -1.0 for i in w.touch]
        beat = w.beats[frame] if frame < len(w.beats) else 0.0
        h = []
        for row, rec, b in zip(self.w_touch, self.w_hh, self.w_beat):
            s = b * beat
            for wi, x in zip(row, touch):
                s += wi * x
            for wi, x in zip(rec, self.h):
                s += wi * x
            h.append(math.tanh(s))
        self.h = h
        out = []
        for row in self.w_hm:
            s = 0.0
            for wi, x in zip(row, h):
                s += wi * x
            out.append(math.tanh(s))
        self.last_inputs = np.array(touch)  # the trace's in_ columns: the touch inputs (the beat is the schedule's)
        self.last_outputs = np.array(out)
        self._targets[:] = [mid + o * half for mid, o, half in zip(w.mid, out, w.half)]
        return self._targets


@dataclass(frozen=True)
class MetronomeSection:
    schedule: str = spec("training", choice("training", "slow", "silence"),
                         "the stimulus (seed 003): training (2, 1.33, 1.66 Hz), slow (1, 1.25, 2.5 Hz), "
                         "silence (1.33 Hz, silence, 2 Hz); 20 pulses each")


class MetronomeKind:
    sections = {"metronome": MetronomeSection}

    def layout(self, exp) -> dict[str, Any]:
        c = exp.controller
        return {"kind": KIND, **plain({"inputs": c.inputs, "hidden": c.hidden, "outputs": c.outputs, "weight": c.weight})}

    def template(self, exp, layout: str) -> GenomeTemplate:
        c = exp.controller
        lo_w, hi_w = c.weight
        free = c.hidden * len(c.inputs) + c.hidden * c.hidden + len(c.outputs) * c.hidden
        lo = np.concatenate([np.full(free, lo_w), np.full(c.hidden, hi_w)])  # the auditory weights: frozen at the maximum
        hi = np.full(free + c.hidden, hi_w)
        mutable = np.concatenate([np.ones(free, bool), np.zeros(c.hidden, bool)])
        return GenomeTemplate(lo, hi, mutable, layout)

    def check(self, exp, robot: RobotInfo, source: str) -> None:
        c = exp.controller
        touch = [n for n in robot.sensors if n.startswith("touch_")]
        for n in c.inputs:
            if n not in touch:
                raise ConfigError("controller.inputs", n, f"a touch sensor of {robot.name}: " + ", ".join(touch), source)
        if c.hidden < 1:
            raise ConfigError("controller.hidden", c.hidden, "at least 1 hidden neuron", source)
        for n in c.outputs:
            if n not in robot.servos:
                raise ConfigError("controller.outputs", n, f"a servo of {robot.name}", source)
        steps = schedule_of(exp).steps
        if exp.simulation.frames < steps:
            raise ConfigError("simulation.frames", exp.simulation.frames,
                              f"at least the {exp.metronome.schedule} schedule's {steps} steps", source)

    def maker(self, exp, robot: RobotInfo, sensors: Sequence[str]):
        wiring = MetronomeWiring(exp, robot, sensors)
        return wiring, lambda values: MetronomeRNN(wiring, values)

    def summary(self, exp) -> str:
        c = exp.controller
        return (f"metronome RNN {len(c.inputs)}+1/{c.hidden}/{len(c.outputs)}  schedule {exp.metronome.schedule}  "
                f"{exp.robot.name}")

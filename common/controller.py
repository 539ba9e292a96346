"""Provides the network controller: a CTRNN wired to a robot's sensors and servos.

The experiment names the input and output neurons (Table 4.2). Each input neuron scales its
sensor onto [-1, 1] by the sensor's range; each servo output maps ``o`` in [-1, 1] onto the
servo's range, ``lo + (o + 1) / 2 * (hi - lo)``. The CPG input neuron is fed with
``sin(frame * 0.1 + o_sinus)``, where ``o_sinus`` is the 'cpg' output neuron's activation
(0 when the experiment has no such output), seed 002, section 3.6.2.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .experiment import Experiment
from .robot_info import CPG, RobotInfo

CPG_RATE = 0.1  # radians per frame


class NetworkController:
    """Turns sensor readings into servo targets, one frame at a time.

    Args:
        experiment: names the inputs, outputs and initial pose.
        robot: the robot's servo and sensor ranges.
        values: the genome's values.
        sensors: the names of the readings given to `act`, in order; by default every servo
            angle (in ``robot.servos`` order) then the robot's other sensors. A servo input not
            among them reads its initial angle (a servo the simulation holds rigid).
    """

    def __init__(self, experiment: Experiment, robot: RobotInfo, values: np.ndarray,
                 sensors: Sequence[str] | None = None):
        c = experiment.controller
        self.pose = robot.initial_pose(experiment.robot.legs, experiment.robot.arms)
        sensors = tuple(sensors) if sensors is not None else (*robot.servos, *robot.sensors)
        inputs = [n for n in c.inputs if n != CPG]
        self.in_lo = np.array([robot.input_range(n)[0] for n in inputs])
        self.in_hi = np.array([robot.input_range(n)[1] for n in inputs])
        self.in_scale = 2.0 / (self.in_hi - self.in_lo)
        self.cpg_out = c.outputs.index(CPG) if CPG in c.outputs else None

        servo_outputs = [n for n in c.outputs if n != CPG]
        self.driven = tuple(servo_outputs)
        self.driven_index = np.array([robot.servos.index(n) for n in servo_outputs], dtype=np.intp)
        self.out_slots = np.array([i for i, n in enumerate(c.outputs) if n != CPG], dtype=np.intp)
        out_lo = np.array([robot.servo_range[n][0] for n in servo_outputs])
        out_hi = np.array([robot.servo_range[n][1] for n in servo_outputs])
        self.out_half = (out_hi - out_lo) / 2.0
        self.out_mid = out_lo + self.out_half  # o in [-1, 1] maps to mid + o * half

        p_init = np.full(len(c.outputs), 0.5)  # the cpg output rests at o_sinus = 0
        start = np.array([self.pose[n] for n in servo_outputs])
        p_init[self.out_slots] = (start - out_lo) / (out_hi - out_lo)
        self.network = experiment.shape.decode(values, p_init)
        # Each input neuron's scaling, (s - lo) * scale - 1, is folded into the weights:
        # V x = (V scale) s + V (-lo scale - 1), the last term the network's constant input. The
        # network then reads the readings themselves, clipped to each input's range (the same as
        # clipping the scaled value to [-1, 1]), in one call: one column per reading (zero weights
        # and a [0, 0] range for readings no input uses), then the CPG.
        self._sensor_slots = [i for i, n in enumerate(c.inputs) if n != CPG]
        self._cpg_in = c.inputs.index(CPG) if CPG in c.inputs else None
        v = self.network.v
        at = {n: j for j, n in enumerate(sensors)}
        self._read = np.array([at.get(n, -1) for n in inputs], dtype=np.intp)  # -1: not read, constant
        clipped_pose = np.clip([self.pose.get(n, 0.0) for n in inputs], self.in_lo, self.in_hi)
        folded = np.zeros((len(v), len(sensors)))
        constant = v[:, self._sensor_slots] @ (-self.in_lo * self.in_scale - 1.0)
        lo, hi = np.zeros(len(sensors)), np.zeros(len(sensors))
        for k, (slot, j) in enumerate(zip(self._sensor_slots, self._read)):
            if j >= 0:
                folded[:, j] += v[:, slot] * self.in_scale[k]
                lo[j], hi[j] = self.in_lo[k], self.in_hi[k]
            else:
                constant += v[:, slot] * self.in_scale[k] * clipped_pose[k]
        cpg = v[:, [self._cpg_in]] if self._cpg_in is not None else np.zeros((len(v), 0))
        self.network.set_input_weights(np.hstack([folded, cpg]), constant)
        self._lo, self._hi = lo, hi
        self._readings = self.network.inputs[: len(sensors)]
        self._constant_readings = clipped_pose
        self.cpg_slot = len(sensors) if self._cpg_in is not None else None
        self.last_outputs = self.network.outputs()
        self._targets = self.network.readout(self.out_slots, self.out_half, self.out_mid)

    @property
    def last_inputs(self) -> np.ndarray:
        """The input neurons' values of the last step (scaled onto [-1, 1]), in the experiment's order."""
        raw = np.where(self._read >= 0, self._readings[self._read], self._constant_readings)
        out = np.empty(len(self._sensor_slots) + (self._cpg_in is not None))
        out[self._sensor_slots] = (raw - self.in_lo) * self.in_scale - 1.0
        if self._cpg_in is not None:
            out[self._cpg_in] = self.network.inputs[self.cpg_slot]
        return out

    def act(self, frame: int, readings) -> np.ndarray:
        """Advances the network one frame; returns the targets of the driven servos (rad, in a
        buffer the next call overwrites).

        ``readings``: a sequence in the order of ``sensors`` (a list is fine: it is read once).
        Per frame numpy's call overhead is the cost, not the arithmetic: few calls, in place."""
        clipped = self._readings
        np.minimum(readings, self._hi, out=clipped)  # np.clip's wrapper costs ~3x these two
        np.maximum(clipped, self._lo, out=clipped)  # (a positional out warns, per call, in numpy 2)
        if self.cpg_slot is not None:
            phase = float(self.last_outputs[self.cpg_out]) if self.cpg_out is not None else 0.0
            self.network.inputs[self.cpg_slot] = math.sin(frame * CPG_RATE + phase)
        self.last_outputs = self.network.step()
        return self._targets()

"""Provides the network controller: a CTRNN wired to a robot's sensors and servos.

The experiment names the input and output neurons (Table 4.2). Each input neuron scales its
sensor onto [-1, 1] by the sensor's range; each servo output maps ``o`` in [-1, 1] onto the
servo's range, ``lo + (o + 1) / 2 * (hi - lo)``. The CPG input neuron is fed with
``sin(frame * 0.1 + o_sinus)``, where ``o_sinus`` is the 'cpg' output neuron's activation
(0 when the experiment has no such output), seed 002, section 3.6.2.
"""

from __future__ import annotations

import math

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

    The sensor vector given to `act` holds every servo angle (in ``robot.servos`` order)
    followed by the robot's other sensors (in ``robot.sensors`` order).
    """

    def __init__(self, experiment: Experiment, robot: RobotInfo, values: np.ndarray):
        c = experiment.controller
        self.pose = robot.initial_pose(experiment.robot.legs, experiment.robot.arms)
        sensor_names = (*robot.servos, *robot.sensors)
        inputs = [n for n in c.inputs if n != CPG]
        self.in_index = np.array([sensor_names.index(n) for n in inputs], dtype=np.intp)
        in_lo = np.array([robot.input_range(n)[0] for n in inputs])
        in_hi = np.array([robot.input_range(n)[1] for n in inputs])
        self.in_lo, self.in_hi, self.in_scale = in_lo, in_hi, 2.0 / (in_hi - in_lo)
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
        # V x = (V scale) s + V (-lo scale - 1), the last term a constant input of 1. The network
        # then reads the sensors themselves, clipped to their ranges (the same as clipping the
        # scaled value to [-1, 1]), as one slice: sensors, then the CPG, then the constant.
        self._sensor_slots = [i for i, n in enumerate(c.inputs) if n != CPG]
        self._cpg_in = c.inputs.index(CPG) if CPG in c.inputs else None
        v, k = self.network.v, len(inputs)
        folded = v[:, self._sensor_slots] * self.in_scale
        constant = v[:, self._sensor_slots] @ (-in_lo * self.in_scale - 1.0)
        cpg = v[:, [self._cpg_in]] if self._cpg_in is not None else np.zeros((len(v), 0))
        self.network.set_input_weights(np.hstack([folded, cpg, constant[:, None]]))
        self.network.inputs[-1] = 1.0
        self._sensor_in = self.network.inputs[:k]
        self.cpg_slot = k if self._cpg_in is not None else None
        self.last_outputs = self.network.outputs()

    @property
    def last_inputs(self) -> np.ndarray:
        """The input neurons' values of the last step (scaled onto [-1, 1]), in the experiment's order."""
        out = np.empty(len(self._sensor_slots) + (self._cpg_in is not None))
        out[self._sensor_slots] = (self._sensor_in - self.in_lo) * self.in_scale - 1.0
        if self._cpg_in is not None:
            out[self._cpg_in] = self.network.inputs[self.cpg_slot]
        return out

    def act(self, frame: int, sensors: np.ndarray) -> np.ndarray:
        """Advances the network one frame; returns the targets of the driven servos (rad).

        Per frame numpy's call overhead is the cost, not the arithmetic: few calls, in place,
        array operands rather than scalars (measured ~2x cheaper per call at these sizes)."""
        np.minimum(sensors[self.in_index], self.in_hi, out=self._sensor_in)  # np.clip's wrapper costs ~10x
        np.maximum(self._sensor_in, self.in_lo, out=self._sensor_in)
        if self.cpg_slot is not None:
            phase = float(self.last_outputs[self.cpg_out]) if self.cpg_out is not None else 0.0
            self.network.inputs[self.cpg_slot] = math.sin(frame * CPG_RATE + phase)
        o = self.last_outputs = self.network.step()
        t = (o[self.out_slots] if self.cpg_out is not None else o) * self.out_half
        t += self.out_mid
        return t

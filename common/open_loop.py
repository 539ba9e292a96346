"""Provides what the open-loop controllers (the Hopf CPG, sums of sines, keyframes, the adaptive
CPG) share: the servos they drive, with their ranges and the initial pose, their targets faded
in from the pose and clipped to those ranges, the checks that they drive servos and read no
sensor, and the kind of a controller that plays a given motion."""

from __future__ import annotations

import numpy as np

from .errors import ConfigError
from .genome import GenomeTemplate
from .robot_info import RobotInfo


class DrivenServos:
    """The servos ``controller.outputs`` names: indices among the robot's, ranges, initial pose."""

    def __init__(self, exp, robot: RobotInfo):
        self.driven = tuple(exp.controller.outputs)
        self.driven_index = np.array([robot.servos.index(s) for s in self.driven], dtype=np.intp)
        self.pose = robot.initial_pose(exp.robot.legs, exp.robot.arms)
        self.lo = np.array([robot.servo_range[s][0] for s in self.driven])
        self.hi = np.array([robot.servo_range[s][1] for s in self.driven])
        self.start_targets = np.array([self.pose[s] for s in self.driven])

    def fade_in(self, q: np.ndarray, t: float, seconds: float) -> np.ndarray:
        """The targets moved from the initial pose to ``q`` over the first ``seconds`` (a
        periodic motion that starts mid-stride from a stand does not jolt the robot)."""
        if t >= seconds:
            return q
        start = self.start_targets
        return start + (t / seconds) * (q - start)

    def clip(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Targets within the servos' ranges, and each as an output in [-1, 1] over its range."""
        q = np.minimum(np.maximum(q, self.lo), self.hi)
        return q, 2 * (q - self.lo) / (self.hi - self.lo) - 1


def check_open_loop(exp, robot: RobotInfo, source: str, what: str, servos: bool = True) -> None:
    """Raises `ConfigError` for an input (``what`` runs open loop) or, with ``servos``, an output
    that is not a servo of the robot."""
    if servos:
        for n in exp.controller.outputs:
            if n not in robot.servos:
                raise ConfigError("controller.outputs", n, f"a servo of {robot.name}", source)
    if exp.controller.inputs:
        raise ConfigError("controller.inputs", list(exp.controller.inputs), f"[] ({what} run open loop)", source)


class OpenLoopController:
    """A controller of `DrivenServos` that reads nothing: its wiring, servos and last outputs."""

    def __init__(self, wiring: DrivenServos, values: np.ndarray):
        w = self.wiring = wiring
        self.pose, self.driven, self.driven_index = w.pose, w.driven, w.driven_index
        self.last_inputs = np.zeros(0)
        self.last_outputs = np.zeros(len(w.driven))


class PlaybackKind:
    """What the kinds whose motion is given, not evolved (keyframes, the learnt CPG), share: an
    empty genome, a layout of the kind and its servos."""

    kind = ""

    def layout(self, exp) -> dict:
        return {"kind": self.kind, "outputs": list(exp.controller.outputs)}

    def template(self, exp, layout: str) -> GenomeTemplate:
        return GenomeTemplate(np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool), layout, start=np.zeros(0))

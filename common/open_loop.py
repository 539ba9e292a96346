"""Provides what the open-loop controllers (the Hopf CPG, sums of sines, keyframes) share: the
servos they drive, with their ranges and the initial pose, their targets clipped to those
ranges, and the checks that they drive servos and read no sensor."""

from __future__ import annotations

import numpy as np

from .errors import ConfigError
from .robot_info import RobotInfo


class DrivenServos:
    """The servos ``controller.outputs`` names: indices among the robot's, ranges, initial pose."""

    def __init__(self, exp, robot: RobotInfo):
        self.driven = tuple(exp.controller.outputs)
        self.driven_index = np.array([robot.servos.index(s) for s in self.driven], dtype=np.intp)
        self.pose = robot.initial_pose(exp.robot.legs, exp.robot.arms)
        self.lo = np.array([robot.servo_range[s][0] for s in self.driven])
        self.hi = np.array([robot.servo_range[s][1] for s in self.driven])

    def fade_in(self, q: np.ndarray, t: float, seconds: float) -> np.ndarray:
        """The targets moved from the initial pose to ``q`` over the first ``seconds`` (a
        periodic motion that starts mid-stride from a stand does not jolt the robot)."""
        if t >= seconds:
            return q
        start = self.start_targets
        return start + (t / seconds) * (q - start)

    @property
    def start_targets(self) -> np.ndarray:
        return np.array([self.pose[s] for s in self.driven])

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

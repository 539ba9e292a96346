"""A toy fitness, plugged in through the registry alone (evofarm_toys.fitness):
forward distance (x) plus the mean height of the robot, two objectives."""

from dataclasses import asdict, dataclass

import numpy as np

from evofarm.common.fitness import FITNESSES


@dataclass(frozen=True)
class Forward:
    fitness: float
    forward: float
    height: float
    N: int
    reason: str

    def to_dict(self):
        return asdict(self)

    def text(self):
        return f"forward {self.forward:.4g} m  height {self.height:.4g} m  N {self.N}"


class ForwardAndHeight:
    objectives = ("fitness", "forward", "height")

    def __call__(self, record):
        p = record.positions
        forward, height = float(p[-1, 0] - p[0, 0]), float(np.mean(p[:, 2]))
        return Forward(forward + height, forward, height, len(p) - 1, record.reason)


FITNESSES["toy-forward"] = ForwardAndHeight()

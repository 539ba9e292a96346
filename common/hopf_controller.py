"""Provides seed 001's controller (``controller.kind = "hopf-cpg"``): the four coupled Hopf
oscillators of `hopf` driving four hip servos, open loop.

``controller.outputs`` names the hips in the oscillators' order: left fore, right fore, left
hind, right hind. Each control frame integrates ``frame_s / dt`` Euler steps; hip i's target is
its initial angle plus ``amplitude_rad * c_i * x_i / sqrt(1.75)`` (so Table 1's gait swings a
hip by ``amplitude_rad`` at c = 1), with c_i the [hopf] section's speed, reduced on one side by
``turn``. The genome is one locus per parameter: an evolved one spans its range, a fixed one
is its [hopf] value; the start genome (`GenomeTemplate.start`) is the section's values.
"""

from __future__ import annotations

import math
from dataclasses import asdict, make_dataclass
from typing import Any, Sequence

import numpy as np

from . import hopf
from .errors import ConfigError
from .genome import GenomeTemplate, plain
from .open_loop import DrivenServos, check_open_loop
from .robot_info import RobotInfo
from .settings import choice, names, number, spec

KIND = "hopf-cpg"
TABLE_1_AMPLITUDE = math.sqrt(hopf.HopfParameters().mu)


class HopfWiring(DrivenServos):
    def __init__(self, exp, robot: RobotInfo):
        super().__init__(exp, robot)
        h = exp.hopf
        self.rest = [self.pose[s] for s in self.driven]
        right = 1.0 - max(0.0, h.turn)
        left = 1.0 - max(0.0, -h.turn)
        self.gains = [h.speed * g for g in (left, right, left, right)]
        self.scale = h.amplitude_rad / TABLE_1_AMPLITUDE
        self.coupling = hopf.GAITS[h.gait]
        self.steps = max(1, round(exp.simulation.frame_s / hopf.DT))
        self.fixed = {n: getattr(h, n) for n in hopf.NAMES}


class HopfController:
    def __init__(self, wiring: HopfWiring, values: np.ndarray):
        self.wiring, self.pose, self.driven, self.driven_index = wiring, wiring.pose, wiring.driven, wiring.driven_index
        params = hopf.HopfParameters(**{n: float(v) for n, v in zip(hopf.NAMES, values)})
        self.cpg = hopf.HopfCPG(params, wiring.coupling)
        self.last_inputs = np.zeros(0)
        self.last_outputs = np.array(self.cpg.x)
        self._targets = np.empty(4)

    def act(self, frame: int, readings) -> np.ndarray:
        w = self.wiring
        x = self.cpg.advance(w.steps)
        self.last_outputs = np.array(x)
        self._targets[:] = [r + a for r, a in zip(w.rest, hopf.hip_commands(x, w.gains, w.scale))]
        return self._targets


def _hopf_section() -> type:
    """Seed 001's CPG (`hopf`): its gait, the six parameters (Table 1's by default) and which of
    them a genome evolves, and how its outputs become hip angles."""
    defaults = hopf.HopfParameters()
    items: list[tuple[str, type, Any]] = [
        ("gait", str, spec("trot", choice(*hopf.GAITS), "the coupling matrix: trot, pace, bound or walk")),
        ("evolve", tuple, spec(hopf.NAMES, names(hopf.NAMES, empty=True),
                               "parameters a genome evolves, each within its range; the others stay as set"))]
    for name, (doc, (lo, hi)) in hopf.PARAMETERS.items():
        items.append((name, float, spec(getattr(defaults, name), number(lo, hi), f"{doc}, {lo:g} to {hi:g}")))
    items += [
        ("speed", float, spec(1.0, number(0.0, 2.0), "c of every hip: the amplitude, hence the speed")),
        ("turn", float, spec(0.0, number(-1.0, 1.0), "the fraction c is reduced by on the right (> 0) or left (< 0) side")),
        ("amplitude_rad", float, spec(0.2, number(0.0, 1.5),
                                      "the hip swing (rad) of x = sqrt(Table 1's mu) at c = 1: hip = amplitude_rad x c / sqrt(1.75)")),
    ]
    return make_dataclass("HopfSection", items, frozen=True)


HopfSection = _hopf_section()


class HopfKind:
    sections = {"hopf": HopfSection}

    def layout(self, exp) -> dict[str, Any]:
        return {"kind": KIND, "outputs": list(exp.controller.outputs), "hopf": plain(asdict(exp.hopf))}

    def template(self, exp, layout: str) -> GenomeTemplate:
        h = exp.hopf
        evolved = np.array([n in h.evolve for n in hopf.NAMES], dtype=bool)
        start = np.array([getattr(h, n) for n in hopf.NAMES], dtype=np.float64)
        lo = np.array([hopf.PARAMETERS[n][1][0] if e else v for n, e, v in zip(hopf.NAMES, evolved, start)])
        hi = np.array([hopf.PARAMETERS[n][1][1] if e else v for n, e, v in zip(hopf.NAMES, evolved, start)])
        return GenomeTemplate(lo, hi, evolved, layout, start=start)

    def check(self, exp, robot: RobotInfo, source: str) -> None:
        c = exp.controller
        if len(c.outputs) != 4 or any(n not in robot.servos for n in c.outputs):
            raise ConfigError("controller.outputs", list(c.outputs),
                              f"four {robot.name} hip servos: left fore, right fore, left hind, right hind", source)
        check_open_loop(exp, robot, source, "the CPG's oscillators", servos=False)

    def maker(self, exp, robot: RobotInfo, sensors: Sequence[str]):
        wiring = HopfWiring(exp, robot)
        return wiring, lambda values: HopfController(wiring, values)

    def summary(self, exp) -> str:
        h = exp.hopf
        evolved = f"evolving {', '.join(h.evolve)}" if h.evolve else "fixed"
        return f"Hopf CPG {h.gait} ({evolved})  {exp.robot.name}"

"""Provides seed 000's sum-of-sines controller (``controller.kind = "sines"``): each driven servo
follows ``q(t) = sum_k a_k sin(b_k t + c_k)`` (`sines`), open loop; the genome is the servos'
(a, b, c) rows in ``controller.outputs`` order, ``[sines] terms`` rows each (the seed: 8).

Ranges: a in [0, pi] rad, b in [0, 60] rad/s, c in [-pi, pi]. ``[sines] start`` holds a fit's
values (`evofarm fit-sines` writes them into an experiment file, which carries them to every
worker): the start genome (`GenomeTemplate.start`), from which the ES or a population drawn
around it begins; with ``evolve_frequencies = false`` the frequencies are the start genome's
(a frequency 0.03 rad/s off moves its sine 0.6 rad in 20 s). ``fade_in_s`` blends the targets
from the initial pose into the sines (a gait fitted mid-stride starts from a stand). A target
outside its servo's range is clipped to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .errors import ConfigError
from .genome import GenomeTemplate
from .open_loop import DrivenServos, OpenLoopController, check_open_loop
from .robot_info import RobotInfo
from .settings import boolean, integer, number, optional_numbers, spec

KIND = "sines"
RANGES = ((0.0, math.pi), (0.0, 60.0), (-math.pi, math.pi))


class SinesWiring(DrivenServos):
    def __init__(self, exp, robot: RobotInfo):
        super().__init__(exp, robot)
        self.terms, self.frame_s, self.fade_in_s = exp.sines.terms, exp.simulation.frame_s, exp.sines.fade_in_s


class SinesController(OpenLoopController):
    wiring: SinesWiring

    def __init__(self, wiring: SinesWiring, values: np.ndarray):
        super().__init__(wiring, values)
        rows = np.asarray(values, dtype=np.float64).reshape(len(wiring.driven), wiring.terms, 3)
        self.a, self.b, self.c = rows[:, :, 0], rows[:, :, 1], rows[:, :, 2]

    def act(self, frame: int, readings) -> np.ndarray:
        w = self.wiring
        t = frame * w.frame_s
        q = np.array([sum(a * math.sin(b * t + c) for a, b, c in zip(ar, br, cr))
                      for ar, br, cr in zip(self.a.tolist(), self.b.tolist(), self.c.tolist())])
        q, self.last_outputs = w.clip(w.fade_in(q, t, w.fade_in_s))
        return q


@dataclass(frozen=True)
class SinesSection:
    terms: int = spec(8, integer(1, 64), "sines per servo (the seed: 8, 24 parameters a servo)")
    start: tuple[float, ...] = spec((), optional_numbers(-1e6, 1e6),
                                    "the start genome, (a, b, c) rows per servo in output order (evofarm fit-sines writes it); [] = none")
    fade_in_s: float = spec(0.0, number(0.0, 60.0), "the targets move from the initial pose to the sines over this time (s)")
    evolve_frequencies: bool = spec(True, boolean(), "a genome's frequencies (b) mutate; false: the start genome's stay")


class SinesKind:
    sections = {"sines": SinesSection}

    def layout(self, exp) -> dict[str, Any]:
        return {"kind": KIND, "outputs": list(exp.controller.outputs), "terms": exp.sines.terms}

    def template(self, exp, layout: str) -> GenomeTemplate:
        n = len(exp.controller.outputs) * exp.sines.terms
        lo = np.tile([r[0] for r in RANGES], n)
        hi = np.tile([r[1] for r in RANGES], n)
        start = np.clip(np.array(exp.sines.start), lo, hi) if exp.sines.start else None
        mutable = np.ones(3 * n, dtype=bool)
        if not exp.sines.evolve_frequencies:
            mutable[1::3] = False  # every b: a fitted gait's harmonics stay harmonics
        return GenomeTemplate(lo, hi, mutable, layout, start=start)

    def check(self, exp, robot: RobotInfo, source: str) -> None:
        check_open_loop(exp, robot, source, "sums of sines")
        n = 3 * exp.sines.terms * len(exp.controller.outputs)
        if exp.sines.start and len(exp.sines.start) != n:
            raise ConfigError("sines.start", f"{len(exp.sines.start)} values", f"{n}: (a, b, c) x {exp.sines.terms} terms "
                              f"x {len(exp.controller.outputs)} servos, or []", source)

    def maker(self, exp, robot: RobotInfo, sensors: Sequence[str]):
        wiring = SinesWiring(exp, robot)
        return wiring, lambda values: SinesController(wiring, values)

    def summary(self, exp) -> str:
        return f"sums of {exp.sines.terms} sines on {len(exp.controller.outputs)} servos  {exp.robot.name}"

"""The fidelity gate (SPEC 4): the DARwIn-OP's own gait must walk on the model.

Each trial runs one experiment for its 20 s with no early termination and reports what the gate
asks of it; `GATE` holds the trials and their requirements. The tests (`test_fidelity_gate.py`)
run them on the shipped defaults, and `tests/benchmarks/fidelity_gate.py` on other settings.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from evofarm.common.experiment import E16_DRIVEN, load_experiment
from evofarm.robots import catalog
from evofarm.worker.evaluation import Evaluator


@dataclass(frozen=True)
class Trial:
    name: str
    preset: str
    gait: dict  # overrides of the preset's [gait]
    outputs: tuple[str, ...] | None = None  # the servos the engine drives (None: the preset's)
    min_distance_m: float = 0.0
    max_distance_m: float | None = None
    min_z_m: float = 0.30


GATE = (
    Trial("standing still", "darwin-walk", {"x_move": 0.0, "z_move": 0.0, "y_swap": 0.0, "z_swap": 0.0,
                                             "pelvis_offset": 0.0}, max_distance_m=0.05),
    Trial("the default gait", "darwin-walk", {}, min_distance_m=1.5),
    Trial("E16's servos driven, the others held", "darwin-walk", {}, outputs=E16_DRIVEN, min_distance_m=1.4),
    Trial("stepping in place", "darwin-walk", {"x_move": 0.0}),
)


def experiment(trial: Trial, simulation: dict | None = None):
    """The trial's experiment: its preset with the gait overrides, nothing ending it early."""
    exp = load_experiment(trial.preset, catalog())
    exp = replace(exp, gait=replace(exp.gait, **trial.gait),
                  fitness=replace(exp.fitness, h_min=0.0, cod_speed=0.0),
                  simulation=replace(exp.simulation, **(simulation or {})))
    if trial.outputs is not None:
        exp = replace(exp, controller=replace(exp.controller, outputs=trial.outputs))
    return exp


def run(trial: Trial, simulation: dict | None = None, timed: bool = False) -> dict:
    """Runs a trial: its distance, lowest torso origin, and whether it passes (``timed``: also the
    wall time of one more evaluation, the world already loaded and placed)."""
    exp = experiment(trial, simulation)
    ev = Evaluator(exp)
    values = exp.template().random(np.random.default_rng(0)).values
    try:
        result = ev.evaluate(values, trace=True)
        if timed:
            t0 = time.perf_counter()
            ev.evaluate(values)
            seconds = time.perf_counter() - t0
    finally:
        ev.close()
    tr = result.traces[0]
    x, y, z = tr.column("x"), tr.column("y"), tr.column("z")
    distance = math.hypot(x[-1] - x[0], y[-1] - y[0])
    passed = (z.min() >= trial.min_z_m and distance >= trial.min_distance_m
              and (trial.max_distance_m is None or distance <= trial.max_distance_m))
    out = {"trial": trial.name, "distance_m": round(distance, 3), "lowest_z_m": round(float(z.min()), 4),
           "seconds": round(float(tr.column("time")[-1]), 2), "passed": bool(passed)}
    if timed:
        out["real_time_factor"] = round(exp.simulation.frames * exp.simulation.frame_s / seconds, 1)
    return out

"""Do a run's networks oscillate at all, and do they while the robot stays up? Seed 002 saw
oscillating networks before 1,000 tournaments in its walking runs, the precursor of a gait. For
the initial population (the run's seeded grid) and the final one, every genome is simulated for
the experiment's full frames twice: with nothing ending it early (h_min and the circle-of-death
off: a fallen robot's network runs on), and with h_min alone (a fall ends it, standing still
does not). The servo targets of the driven leg servos are tested with the gait analysis'
oscillation rule (autocorrelation peak >= 0.5 at 0.25-2.5 s, >= 2 degrees, after the first
second). Printed per run and population, as JSON: how many networks oscillate when nothing
stops them, how many keep the robot up for the whole run, and how many oscillate while up.

Run: .venv/bin/python -m tests.benchmarks.oscillation runs/RUN [runs/RUN ...]
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from evofarm.common.gait import analyse
from evofarm.robots import catalog
from evofarm.server.runner import fresh_strategy, read_run
from evofarm.worker.evaluation import Evaluator


def oscillating(ev: Evaluator, values: np.ndarray) -> tuple[bool, bool]:
    """Whether the evaluation ran its full frames, and whether its driven leg servos' targets
    oscillated."""
    exp, robot = ev.experiment, catalog()[ev.experiment.robot.name]
    result = ev.evaluate(values, trace=True)
    tr = result.traces[0]
    legs = [n for n in exp.controller.outputs if n.startswith(("Leg", "Ankle", "PelvY"))]
    targets = {}
    for n in legs:
        lo, hi = robot.servo_range[n]
        targets[n] = np.degrees(lo + (tr.column(f"out_{n}") + 1.0) / 2.0 * (hi - lo))
    full = result.components[0].N == exp.simulation.frames
    return full, analyse(tr.column("time"), tr.rows[:, 2:4], targets).oscillating


def report(run_dir: Path) -> dict:
    run = read_run(run_dir)
    exp = run.experiment
    free = Evaluator(replace(exp, fitness=replace(exp.fitness, h_min=0.0, cod_speed=0.0)))
    upright = Evaluator(replace(exp, fitness=replace(exp.fitness, cod_speed=0.0)), world=free.world)
    out = {"run": str(run_dir), "tournaments": run.strategy.tournaments}
    for name, cells in (("initial", fresh_strategy(exp, run.first).grid.cells), ("final", run.strategy.grid.cells)):
        up = [oscillating(upright, ind.genome.values) for ind in cells]
        out[name] = {"cells": len(cells), "network_oscillates": sum(oscillating(free, ind.genome.values)[1] for ind in cells),
                     "stays_up": sum(full for full, _ in up), "oscillates_while_up": sum(full and osc for full, osc in up)}
    free.close()
    return out


def main(argv: list[str]) -> None:
    for arg in argv:
        print(json.dumps(report(Path(arg))), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])

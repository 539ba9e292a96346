"""Measurement: one preset's start genome (or a random one) under several physics settings
side by side: does its behaviour depend on the sub-steps and solver iterations (a model's result
should not)? Prints each setting's fitness, why it ended, the sideways drift and the time.

Run: .venv/bin/python -m tests.benchmarks.settings_sweep [--preset nao-walk] [--settings substeps=4 substeps=8 ...]
A setting is `field=value[,field=value]` of [simulation]; the default sweep is the one the NAO's
teaching gait was chosen by (docs/systems/nao.md), and more.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import fields, replace

import numpy as np

from evofarm.common.experiment import load_experiment
from evofarm.robots import catalog
from evofarm.worker.evaluation import Evaluator

DEFAULT = ["substeps=2", "substeps=4", "substeps=8", "substeps=16", "substeps=4,solver_iterations=100",
           "substeps=8,solver_iterations=100"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="nao-walk")
    ap.add_argument("--settings", nargs="+", default=DEFAULT)
    args = ap.parse_args()
    base = load_experiment(args.preset, catalog())
    kinds = {f.name: f.type for f in fields(base.simulation)}
    t = base.template()
    genome = t.start if t.start is not None else t.random(np.random.default_rng(0)).values
    print("| setting | fitness | end | sideways (m) | seconds |")
    print("|---|---|---|---|---|")
    for setting in args.settings:
        values = {}
        for part in setting.split(","):
            name, value = part.split("=")
            values[name] = (int if kinds[name] in (int, "int") else float)(value)
        exp = replace(base, simulation=replace(base.simulation, **values))
        ev = Evaluator(exp)
        try:
            start = time.perf_counter()
            result = ev.evaluate(genome, trace=True)
            took = time.perf_counter() - start
        finally:
            ev.close()
        y = result.traces[0].column("y")
        print(f"| {setting} | {result.fitness:.3f} | {result.reason} | {y[-1] - y[0]:+.2f} | {took:.2f} |")


if __name__ == "__main__":
    main()

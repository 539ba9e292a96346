"""What darwin-e16's fitness pays between standing and walking: the ROBOTIS gait with ever
smaller steps, scored under E16's own criteria (F4, h_min 27 cm, the circle-of-death growing at
1/20 m/s from 1 s), driving E16's ten servos with the others held (the gate's trial). For each
step length: the fitness and its components, how the evaluation ended and when, the distance
from the start at 1 s (the circle's radius then: 5 cm) and at the end.

Run: .venv/bin/python -m tests.benchmarks.landscape [--steps 0,5,10,20] [--period-ms 600] [--cod-start-s S] [--all-servos]
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

import numpy as np

from evofarm.common.experiment import E16_DRIVEN, load_experiment
from evofarm.robots import catalog
from evofarm.worker.evaluation import Evaluator


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", default="0,2.5,5,7.5,10,12.5,15,20,25,30", help="step lengths (mm)")
    parser.add_argument("--period-ms", type=float, default=600.0)
    parser.add_argument("--cod-start-s", type=float, default=1.0)
    parser.add_argument("--all-servos", action="store_true", help="the engine drives all its 14 servos")
    args = parser.parse_args(argv)
    e16 = load_experiment("darwin-e16", catalog())
    base = load_experiment("darwin-walk", catalog())
    base = replace(base, fitness=replace(e16.fitness, cod_start_s=args.cod_start_s),
                   controller=base.controller if args.all_servos else replace(base.controller, outputs=E16_DRIVEN))
    ev = None
    for step in map(float, args.steps.split(",")):
        exp = replace(base, gait=replace(base.gait, x_move=step, period_ms=args.period_ms))
        ev = Evaluator(exp, world=ev.world if ev else None)
        result = ev.evaluate(exp.template().random(np.random.default_rng(0)).values, trace=True)
        tr, c = result.traces[0], result.components[0]
        x, y, t = tr.column("x"), tr.column("y"), tr.column("time")
        at1 = int(np.searchsorted(t, 1.0))
        print(json.dumps({"step_mm": step, "fitness": round(result.fitness, 2), "ended_by": c.reason,
                          "ended_at_s": round(float(t[-1]), 2),
                          "distance_at_1s_m": round(math.hypot(x[at1] - x[0], y[at1] - y[0]), 4) if at1 < len(t) else None,
                          "distance_m": round(math.hypot(x[-1] - x[0], y[-1] - y[0]), 3),
                          "Delta_m": round(c.Delta, 3), "beta": c.beta, "alpha": round(c.alpha, 3)}), flush=True)


if __name__ == "__main__":
    main()

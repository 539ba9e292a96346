"""Do random networks let the robot stand? For each weight range, N random genomes of an
experiment (its other loci as its ranges say) are simulated with h_min alone ending them (no
circle-of-death): how many keep the robot up for all the frames, and the median frames up.

Run: .venv/bin/python -m tests.benchmarks.standing [--experiment darwin-e16] [--weights 5,2,1,0.5] [--genomes 56]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np

from evofarm.common.experiment import load_experiment
from evofarm.robots import catalog
from evofarm.worker.evaluation import Evaluator


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="darwin-e16")
    parser.add_argument("--weights", default="5,2,1,0.5", help="weight ranges +-W to try")
    parser.add_argument("--genomes", type=int, default=56)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    base = load_experiment(args.experiment, catalog())
    for w in map(float, args.weights.split(",")):
        exp = replace(base, controller=replace(base.controller, weight=(-w, w)),
                      fitness=replace(base.fitness, cod_speed=0.0))
        ev, rng = Evaluator(exp), np.random.default_rng(args.seed)
        frames = [ev.evaluate(exp.template().random(rng).values).components[0].N for _ in range(args.genomes)]
        ev.close()
        print(json.dumps({"weights": w, "genomes": args.genomes,
                          "stay_up": sum(n == exp.simulation.frames for n in frames),
                          "median_frames_up": int(np.median(frames))}), flush=True)


if __name__ == "__main__":
    main()

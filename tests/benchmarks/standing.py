"""Do random networks let the robot stand? For each weight range, N random genomes of an
experiment (its other loci as its ranges say) are simulated with h_min alone ending them (no
circle-of-death): how many keep the robot up for all the frames, and the median frames up.
With --offsets-deg, no network: the driven servos hold their initial angles plus a uniform
random offset of up to each D degrees, to see how far from its pose the robot still stands.

Run: .venv/bin/python -m tests.benchmarks.standing [--experiment darwin-e16] [--weights 5,2,1,0.5] [--genomes 56] [--tau LO,HI]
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
    parser.add_argument("--tau", help="time-constant range LO,HI (frames) instead of the experiment's")
    parser.add_argument("--offsets-deg", help="hold the pose plus random offsets of up to each D degrees instead")
    args = parser.parse_args(argv)
    base = load_experiment(args.experiment, catalog())
    if args.offsets_deg:
        return offsets(base, [float(d) for d in args.offsets_deg.split(",")], args.genomes, args.seed)
    if args.tau:
        base = replace(base, controller=replace(base.controller, tau=tuple(map(float, args.tau.split(",")))))
    for w in map(float, args.weights.split(",")):
        exp = replace(base, controller=replace(base.controller, weight=(-w, w)),
                      fitness=replace(base.fitness, cod_speed=0.0))
        ev, rng = Evaluator(exp), np.random.default_rng(args.seed)
        frames = [ev.evaluate(exp.template().random(rng).values).components[0].N for _ in range(args.genomes)]
        ev.close()
        print(json.dumps({"weights": w, "tau": list(exp.controller.tau), "genomes": args.genomes,
                          "stay_up": sum(n == exp.simulation.frames for n in frames),
                          "median_frames_up": int(np.median(frames))}), flush=True)


def offsets(exp, degrees: list[float], n: int, seed: int) -> None:
    """The robot holding its pose plus a fixed random offset per driven servo: stands or falls."""
    ev = Evaluator(replace(exp, fitness=replace(exp.fitness, cod_speed=0.0)))
    world, pose, h_min = ev.world, ev.wiring.pose, exp.fitness.h_min
    names = [world.servos[i] for i in world.movable]
    driven = set(exp.controller.outputs)
    rng = np.random.default_rng(seed)
    for d in degrees:
        frames = []
        for _ in range(n):
            targets = [pose[m] + (np.radians(rng.uniform(-d, d)) if m in driven else 0.0) for m in names]
            world.start(pose)
            world.drive(targets)
            up = exp.simulation.frames
            for i in range(1, exp.simulation.frames + 1):
                world.step_frame()
                if world.sense()[0][2] < h_min:
                    up = i
                    break
            frames.append(up)
        print(json.dumps({"offsets_deg": d, "poses": n, "stay_up": sum(f == exp.simulation.frames for f in frames),
                          "median_frames_up": int(np.median(frames))}), flush=True)
    ev.close()


if __name__ == "__main__":
    main()

"""Benchmark: a full DARwIn-OP evaluation against the raw physics of the same model and steps.

Full = sensing, CTRNN, servo commands, termination checks and fitness, 640 frames (a genome
whose network holds the initial pose, under an experiment without early termination, so both
runs simulate the same standing robot for all 640 frames). Raw = restore, command the pose
once, step the same number of sub-steps: no sensing, no network (the limit). Runs alternate
and the best of each is kept (the machine is noisy); the ratio is what to compare.

Run: .venv/bin/python -m tests.benchmarks.bench_evaluation [--repeats N] [--experiment NAME]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from evofarm.common.experiment import FitnessSection, load_experiment
from evofarm.robots import catalog
from evofarm.worker.evaluation import Evaluator


def standing_genome(exp) -> np.ndarray:
    values = exp.template().random(np.random.default_rng(0)).values
    values[exp.shape.n_neurons + exp.shape.n_hidden :] = 0.0  # every weight zero
    return values


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--experiment", default="darwin-e16")
    args = parser.parse_args(argv)
    exp = load_experiment(args.experiment, catalog())
    exp = replace(exp, fitness=replace(FitnessSection(version="F2"), h_min=0.0))  # never ends early
    ev = Evaluator(exp)
    world, values = ev.world, standing_genome(exp)
    pose = ev.robot.initial_pose(exp.robot.legs, exp.robot.arms)
    frames = exp.simulation.frames
    ev.evaluate(values)  # places the robot and saves its state

    def raw() -> float:
        t0 = time.perf_counter()
        world.start(pose)
        for _ in range(frames):
            world.step_frame()
        return time.perf_counter() - t0

    def full() -> float:
        t0 = time.perf_counter()
        result = ev.evaluate(values)
        assert result.components[0].N == frames
        return time.perf_counter() - t0

    best_raw = best_full = float("inf")
    for _ in range(args.repeats):
        best_raw = min(best_raw, raw())
        best_full = min(best_full, full())
    sim_s = frames * exp.simulation.frame_s
    s = exp.simulation
    print(f"{args.experiment}, {frames} frames of {s.frame_s * 1000:g} ms, {s.substeps} sub-steps, "
          f"{s.solver_iterations} solver iterations, best of {args.repeats}")
    print(f"raw physics      {best_raw * 1000:7.1f} ms")
    print(f"full evaluation  {best_full * 1000:7.1f} ms")
    print(f"ratio full/raw   {best_full / best_raw:7.3f}")
    print(f"evaluations/s per core {1 / best_full:.2f}; real-time factor {sim_s / best_full:.1f}x")


if __name__ == "__main__":
    main()

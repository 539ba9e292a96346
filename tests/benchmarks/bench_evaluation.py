"""Benchmark: a full DARwIn-OP evaluation against the raw physics of the same model and steps.

Full = sensing, CTRNN, servo commands, termination checks and fitness, 640 frames (a genome
whose network holds the initial pose, under an experiment without early termination, so both
runs simulate the same standing robot for all 640 frames). Raw = restore, command the pose
once, step the same number of sub-steps: no sensing, no network (the limit). Runs alternate in
turn; this virtual machine's speed changes from one run to the next (identical runs gave ratios
of 0.93 and 1.36), so the full evaluation's own physics steps are timed too: full / its own
physics is a ratio measured within one run, which such drift cannot bias.

Run: .venv/bin/python -m tests.benchmarks.bench_evaluation [--repeats N] [--experiment NAME]
"""

from __future__ import annotations

import argparse
import statistics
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
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--experiment", default="darwin-e16")
    args = parser.parse_args(argv)
    exp = load_experiment(args.experiment, catalog())
    exp = replace(exp, fitness=replace(FitnessSection(version="F2"), h_min=0.0))  # never ends early
    ev = Evaluator(exp)
    world, values = ev.world, standing_genome(exp)
    pose = ev.robot.initial_pose(exp.robot.legs, exp.robot.arms)
    frames = exp.simulation.frames
    ev.evaluate(values)  # places the robot and saves its state

    clock = time.perf_counter
    physics = [0.0]  # time inside the full evaluation's physics steps
    step_frame = world.step_frame

    def timed_step(push=None):
        t0 = clock()
        step_frame(push)
        physics[0] += clock() - t0

    def raw() -> float:
        t0 = clock()
        world.start(pose)
        for _ in range(frames):
            step_frame()
        return clock() - t0

    def full() -> tuple[float, float]:
        physics[0] = 0.0
        world.step_frame = timed_step
        t0 = clock()
        try:
            result = ev.evaluate(values)
        finally:
            world.step_frame = step_frame
        assert result.components[0].N == frames
        return clock() - t0, physics[0]

    runs = [(raw(), *full()) for _ in range(args.repeats)]  # alternating, so drift hits both alike
    over_raw = sorted(f / r for r, f, _ in runs)
    over_own = sorted(f / ph for _, f, ph in runs)
    best_raw, best_full = min(r for r, _, _ in runs), min(f for _, f, _ in runs)
    sim_s = frames * exp.simulation.frame_s
    s = exp.simulation
    print(f"{args.experiment}, {frames} frames of {s.frame_s * 1000:g} ms, {s.substeps} sub-steps, "
          f"{s.solver_iterations} solver iterations, {args.repeats} alternating runs")
    print(f"raw physics        {best_raw * 1000:7.1f} ms (best)")
    print(f"full evaluation    {best_full * 1000:7.1f} ms (best)")
    print(f"ratio full/raw     {statistics.median(over_raw):7.3f} median ({over_raw[0]:.3f}-{over_raw[-1]:.3f}); "
          f"{best_full / best_raw:.3f} of the bests")
    print(f"ratio full/its own physics {statistics.median(over_own):.3f} median ({over_own[0]:.3f}-{over_own[-1]:.3f})")
    print(f"evaluations/s per core {1 / best_full:.2f}; real-time factor {sim_s / best_full:.1f}x")


if __name__ == "__main__":
    main()

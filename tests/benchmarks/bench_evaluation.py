"""Benchmark: a full DARwIn-OP evaluation against the raw physics of the same model and steps.

Full = sensing, CTRNN, servo commands, termination checks and fitness, 640 frames (a genome
whose network holds the initial pose, under an experiment without early termination, so both
runs simulate the same standing robot for all 640 frames). Raw = restore, command the pose
once, step the same number of sub-steps: no sensing, no network (the limit). Runs alternate in
turn; this virtual machine's speed changes from one run to the next (identical runs gave ratios
of 0.93 and 1.36), so the full evaluation's own physics steps are timed too: full / its own
physics is a ratio measured within one run, which such drift cannot bias.

With --parts: where a frame's time goes, as a loop of physics steps to which one part is added
at a time (the servo command and PyBullet's three state reads, then the IMU's arithmetic, the
network, the bookkeeping), each loop's time over its own physics, alternating. With
--side-by-side N: how much this machine's cores slow each other, the mean time of the same
random genomes' evaluations in one process alone and in N processes at once.

Run: .venv/bin/python -m tests.benchmarks.bench_evaluation [--repeats N] [--experiment NAME] [--parts | --side-by-side N]
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np

from evofarm.common.controller import NetworkController
from evofarm.common.experiment import FitnessSection, load_experiment
from evofarm.robots import catalog
from evofarm.worker.evaluation import Evaluator
from evofarm.worker.simulation import p


def standing_genome(exp) -> np.ndarray:
    values = exp.template().random(np.random.default_rng(0)).values
    values[exp.shape.n_neurons + exp.shape.n_hidden :] = 0.0  # every weight zero
    return values


def parts(ev, values, repeats: int) -> None:
    """Ratios to its own physics of a frame loop with one more part each time."""
    world, clock = ev.world, time.perf_counter
    pose, check = ev.wiring.pose, ev.termination.check
    r, cid, joints = world.robot, world.cid, world.joints
    hold = [pose[world.servos[i]] for i in world.movable]
    slots = np.searchsorted(world.movable, ev.wiring.driven_index)  # the network's servos among them

    def loop(level: int) -> float:
        ctrl = NetworkController(ev.wiring, values)
        world.start(pose)
        o, reading = world.sense(first=True)
        path, readings, physics = [], [], 0.0
        t0 = clock()
        targets = np.array(hold)
        for i in range(1, ev.experiment.simulation.frames + 1):
            if level >= 3:
                targets[slots] = ctrl.act(i - 1, reading)
            world.drive(targets.tolist())
            t1 = clock()
            world.step_frame()
            physics += clock() - t1
            if level >= 2:
                o, reading = world.sense()
            else:
                p.getJointStates(r, joints, physicsClientId=cid)
                p.getBasePositionAndOrientation(r, physicsClientId=cid)
                p.getBaseVelocity(r, physicsClientId=cid)
            if level >= 4:
                path.append(o)
                readings.append(reading)
                math.isfinite(o[0] + o[1] + o[2])
                check(i, o[0], o[1], o[2], 0.0, 0.0)
        return (clock() - t0) / physics

    names = {1: "servo command + 3 state reads", 2: "+ the IMU's arithmetic", 3: "+ the network", 4: "+ bookkeeping"}
    runs = {k: [] for k in names}
    for _ in range(repeats):
        for k in names:
            runs[k].append(loop(k))
    for k, name in names.items():
        print(f"{name:32s} {statistics.median(runs[k]):.4f} of its own physics (median of {repeats})")


def side_by_side(experiment: str, n: int) -> None:
    """Mean evaluation time of the same genomes alone and in n processes at once, twice."""
    cmd = [sys.executable, "-m", "tests.benchmarks.bench_evaluation", "--experiment", experiment, "--time-random"]
    alone, together = [], []
    for _ in range(2):
        alone.append(float(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout))
        procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(n)]
        together += [float(q.communicate()[0]) for q in procs]
    print(f"mean evaluation alone {statistics.mean(alone) * 1000:.1f} ms, {n} at once "
          f"{statistics.mean(together) * 1000:.1f} ms each: {statistics.mean(together) / statistics.mean(alone):.2f}x")


def time_random(exp) -> None:
    ev, rng = Evaluator(exp), np.random.default_rng(7)
    genomes = [exp.template().random(rng).values for _ in range(17)]
    ev.evaluate(genomes[0])
    t0 = time.perf_counter()
    for g in genomes[1:]:
        ev.evaluate(g)
    print((time.perf_counter() - t0) / 16)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--experiment", default="darwin-e16")
    parser.add_argument("--parts", action="store_true", help="where a frame's time goes")
    parser.add_argument("--side-by-side", type=int, metavar="N", help="N processes at once against one alone")
    parser.add_argument("--time-random", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.side_by_side:
        return side_by_side(args.experiment, args.side_by_side)
    exp = load_experiment(args.experiment, catalog())
    exp = replace(exp, fitness=replace(FitnessSection(version="F2"), h_min=0.0))  # never ends early
    if args.time_random:
        return time_random(exp)
    ev = Evaluator(exp)
    if args.parts:
        return parts(ev, standing_genome(exp), args.repeats)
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

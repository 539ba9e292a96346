"""Can this model walk with an experiment's servos at all? Scripted sine gaits, no network.

Evolution found only lunges (docs/science-darwin.md). This asks the model, not evolution:
the experiment's world is driven by open-loop gaits, each servo of the hip pitch, knee and ankle
pitch pairs following its initial angle plus a sine (left and right half a period apart, the
model's left angles mirrored), for a grid of frequencies, amplitudes and phase leads; each gait
runs the experiment's frames on flat ground and ends when the robot falls below h_min. Printed,
as JSON lines: how many gaits kept it up the whole time, the ones that went farthest (distance
from the start), and the ones the experiment's fitness ranks highest (under its own h_min and
circle-of-death), to compare with what evolution found.

Run: .venv/bin/python -m tests.benchmarks.gait_probe [--experiment darwin-e16] [--top 5]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math

import numpy as np

from evofarm.common import fitness as fit
from evofarm.common.experiment import load_experiment
from evofarm.robots import catalog
from evofarm.worker.evaluation import Evaluator

# (right servo, left servo): the sagittal joints a walk needs; left angles mirror the right's.
PAIRS = {"hip": ("LegUpperR", "LegUpperL"), "knee": ("LegLowerR", "LegLowerL"), "ankle": ("AnkleR", "AnkleL")}


def run_gait(ev: Evaluator, pose, hz, amp, lead) -> dict:
    """One scripted gait (``amp`` and ``lead``, rad and radians of phase, per joint kind): its
    distance over the experiment's frames when only a fall ends it, and the fitness and
    termination the experiment's own criteria (h_min, circle-of-death) would have given it."""
    world, exp = ev.world, ev.experiment
    s, term = exp.simulation, ev.termination
    index = {n: k for k, n in enumerate(world.servos[i] for i in world.movable)}
    base = np.array([pose[world.servos[i]] for i in world.movable])
    driven = set(exp.controller.outputs)
    slots = [(kind, index[r], index[l]) for kind, (r, l) in PAIRS.items() if r in driven and l in driven]
    world.start(pose)
    o, reading = world.sense(first=True)
    path, readings, ended = [o], [reading], None
    for i in range(1, s.frames + 1):
        t = (i - 1) * s.frame_s
        targets = base.copy()
        for kind, r, l in slots:
            targets[r] += amp[kind] * math.sin(2 * math.pi * hz * t + lead[kind])
            targets[l] -= amp[kind] * math.sin(2 * math.pi * hz * t + lead[kind] + math.pi)  # mirrored
        world.drive(targets.tolist())
        world.step_frame()
        o, reading = world.sense()
        path.append(o)
        readings.append(reading)
        why = term.check(i, o[0], o[1], o[2], path[0][0], path[0][1])
        if ended is None and why is not None:
            ended = (i, why)
        if o[2] < exp.fitness.h_min:
            break
    n, why = ended or (s.frames, fit.TIME_LIMIT)
    result, _, _ = ev.score(path[: n + 1], readings[: n + 1], why, ev.wiring.driven_index)  # as the experiment would have ended it
    first, last = path[0], path[-1]
    return {"stood": last[2] >= exp.fitness.h_min and len(path) == s.frames + 1,
            "distance_m": round(math.dist(last[:2], first[:2]), 3), "forward_m": round(last[0] - first[0], 3),
            "fitness": round(result.fitness, 2), "ended_by": why, "ended_at_s": round(n * s.frame_s, 2)}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="darwin-e16")
    parser.add_argument("--top", type=int, default=5)
    args = parser.parse_args(argv)
    exp = load_experiment(args.experiment, catalog())
    ev = Evaluator(exp)
    pose = ev.robot.initial_pose(exp.robot.legs, exp.robot.arms)
    results = []
    grid = itertools.product((0.5, 1.0, 1.5, 2.0), (0.1, 0.2, 0.35), (0.0, 0.2, 0.4), (0.0, 0.15),
                             (0.0, math.pi / 2, -math.pi / 2), (1.0, -1.0))
    for hz, hip, knee, ankle, knee_lead, direction in grid:
        if knee == ankle == 0.0 and knee_lead != 0.0:
            continue  # the lead moves nothing
        amp = {"hip": direction * hip, "knee": knee, "ankle": ankle}
        lead = {"hip": 0.0, "knee": knee_lead, "ankle": knee_lead}
        results.append({"hz": hz, **{k: round(v, 3) for k, v in amp.items()}, "knee_lead": round(knee_lead, 3),
                        **run_gait(ev, pose, hz, amp, lead)})
    stood = [r for r in results if r["stood"]]
    print(json.dumps({"experiment": args.experiment, "gaits": len(results), "stood_all_frames": len(stood),
                      "farthest_standing_m": max((r["distance_m"] for r in stood), default=0.0),
                      "best_fitness": max(r["fitness"] for r in results)}))
    print("farthest that stood:")
    for r in sorted(stood, key=lambda r: -r["distance_m"])[: args.top]:
        print(json.dumps(r))
    print("highest fitness:")
    for r in sorted(results, key=lambda r: -r["fitness"])[: args.top]:
        print(json.dumps(r))
    ev.close()


if __name__ == "__main__":
    main()

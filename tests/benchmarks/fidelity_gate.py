"""Benchmark: which simulation settings pass the fidelity gate, and how fast each runs.

For each setting of sub-steps x solver iterations (and the servo settings given), the gate's
trials (`tests/gate.py`: standing still, the default ROBOTIS gait, the same gait with E16's
servos driven and the others held, stepping in place) and four more of the default gait (foot
friction 0.8 and 1.2, steps of 15 and 25 mm), each 20 s; then the real-time factor of the
default gait's evaluation (simulated seconds per wall second, one core). One JSON line per
setting.

Run: .venv/bin/python -m tests.benchmarks.fidelity_gate [--grid 2x50,3x30,...] [--old]
  --old: the settings before the gate (servo gain 62.5, 5.76 rad/s, no acceleration limit, rigid holders)
"""

from __future__ import annotations

import argparse
import json
import statistics
from dataclasses import replace

from tests.gate import GATE, run

MORE = (
    replace(GATE[1], name="friction 0.8"), replace(GATE[1], name="friction 1.2"),
    replace(GATE[1], name="15 mm steps", gait={"x_move": 15.0}, min_distance_m=1.0),
    replace(GATE[1], name="25 mm steps", gait={"x_move": 25.0}),
)
FRICTION = {"friction 0.8": 0.8, "friction 1.2": 1.2}
OLD = {"servo_gain": 62.5, "servo_max_velocity": 5.76, "servo_acceleration": 0.0, "joint_damping": 0.0,
       "hold": "fixed"}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", default="2x30,2x50,3x15,3x30,3x50,4x20,4x30,4x50")
    parser.add_argument("--old", action="store_true", help="the servo and holders before the gate")
    args = parser.parse_args(argv)
    for cell in args.grid.split(","):
        substeps, iterations = map(int, cell.split("x"))
        sim = {"substeps": substeps, "solver_iterations": iterations, **(OLD if args.old else {})}
        results = [run(t, {**sim, "friction": FRICTION.get(t.name, 1.0)}, timed=t is GATE[1])
                   for t in (*GATE, *MORE)]
        rtf = next(r["real_time_factor"] for r in results if "real_time_factor" in r)
        print(json.dumps({"setting": cell, **({"old": True} if args.old else {}),
                          "gate": f"{sum(r['passed'] for r in results[:len(GATE)])}/{len(GATE)}",
                          "all": f"{sum(r['passed'] for r in results)}/{len(results)}",
                          "failed": [r["trial"] for r in results if not r["passed"]],
                          "default_gait_m": results[1]["distance_m"],
                          "median_m": statistics.median(r["distance_m"] for r in results[1:]),
                          "real_time_factor": rtf}), flush=True)


if __name__ == "__main__":
    main()

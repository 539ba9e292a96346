"""Reports what evolution reached in run directories: the best individual re-simulated from the
run directory alone (fitness, components, distance, termination reason), whether it walks (an
oscillating gait with locomotion, no fall, at least 1 m from the start: seed 002's behaviour),
at which tournament the first new best oscillated and the first walked, evaluations per second
and wall time.

Run: .venv/bin/python -m tests.benchmarks.science_report runs/RUN [runs/RUN ...]
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

from evofarm.common import fitness as fit
from evofarm.server.run_reader import best_individual
from evofarm.server.runner import read_run
from evofarm.worker.evaluation import Evaluator
from evofarm.worker.replay import gait_of, replay


WALK_M = 1.0


def walks(result, gait) -> bool:
    """Seed 002's walking: oscillating, locomotion, no fall, at least 1 m from the start."""
    return (gait.oscillating and gait.locomotion and gait.distance_m >= WALK_M
            and fit.FELL not in result.reason)


def report(run_dir: Path) -> dict:
    run = read_run(run_dir)
    exp = run.experiment
    ev = Evaluator(exp)
    best = best_individual(run_dir, run)
    result = replay(exp, best, ev)
    gait = gait_of(exp, result)
    first_oscillating = first_locomotion = first_walker = None
    history = run_dir / "bests.jsonl"
    if history.is_file():
        for line in history.read_text().splitlines():
            rec = json.loads(line)
            r = replay(exp, rec, ev)
            g = gait_of(exp, r)
            if g.oscillating and first_oscillating is None:
                first_oscillating = rec["at_tournament"]
            if g.locomotion and first_locomotion is None:
                first_locomotion = rec["at_tournament"]
            if walks(r, g) and first_walker is None:
                first_walker = rec["at_tournament"]
    rows = list(csv.DictReader(open(run_dir / "stats.csv")))
    last = rows[-1] if rows else {}
    wall = float(last.get("wall_time_s", "nan"))
    evals = int(last.get("evaluations", 0))
    ev.close()
    c = result.components[0]
    return {
        "run": str(run_dir), "seed": exp.evolution.seed, "tournaments": int(last.get("steps", last.get("tournaments", 0))),
        "evaluations": evals, "wall_time_s": wall, "evaluations_per_s": evals / wall if wall else None,
        "best_id": best["id"], "best_fitness_stored": best["fitness"], "best_fitness_replayed": result.fitness,
        "components": c.to_dict(), "distance_m": gait.distance_m, "duration_s": gait.duration_s,
        "oscillating": gait.oscillating, "locomotion": gait.locomotion, "period_s": gait.period_s,
        "walks": walks(result, gait), "first_walker_at_tournament": first_walker,
        "first_oscillating_best_at_tournament": first_oscillating,
        "first_locomotion_best_at_tournament": first_locomotion,
    }


def main(argv: list[str]) -> None:
    for arg in argv:
        print(json.dumps(report(Path(arg))))


if __name__ == "__main__":
    main(sys.argv[1:])

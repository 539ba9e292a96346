"""Provides a finished run's row: what the study tables need, made from its run directory
alone (the best individual and each earlier new best replayed)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .behaviours import Behaviour

def run_row(run_dir: Path, experiment: str, seed: int, behaviours: tuple[Behaviour, ...]) -> dict[str, Any]:
    """One row of runs.csv: experiment, seed, tournaments (the strategy's steps; `unit` says
    what they are), evaluations, wall time, the best's fitness, the first population's best,
    the best's components (its fitness' own: alpha ... P for seed 002's, f_r, f_e, f_m for the
    rhythm's) and distance (replayed), and for each behaviour whether the best shows it and the
    steps and evaluations at which a new best first did."""
    from evofarm.server.run_reader import best_individual
    from evofarm.server.runner import read_run
    from evofarm.worker.evaluation import Evaluator
    from evofarm.worker.replay import gait_of, replay

    run = read_run(run_dir)
    exp = run.experiment
    ev = Evaluator(exp)
    try:
        best = best_individual(run_dir, run)
        result = replay(exp, best, ev)
        gait = gait_of(exp, result)
        first: dict[str, tuple[int, int] | None] = {b.name: None for b in behaviours}
        history = run_dir / "bests.jsonl"
        for line in history.read_text().splitlines() if history.is_file() else ():
            if all(first.values()):
                break
            rec = json.loads(line)
            r = replay(exp, rec, ev)
            g = gait_of(exp, r)
            for b in behaviours:
                if first[b.name] is None and b.shown_by(r.reason, g):
                    first[b.name] = (rec["at_tournament"], rec.get("at_evaluation"))
        archive = _archive_columns(exp, run.strategy, behaviours, ev)
    finally:
        ev.close()
    wall = max(run.replayed.elapsed_s, (run.checkpoint or {}).get("elapsed_s", 0.0))
    components = {k: v for k, v in result.components[0].to_dict().items() if k != "fitness"}
    row: dict[str, Any] = {
        "experiment": experiment, "seed": seed, "farm": run_dir.name,
        "tournaments": run.strategy.steps, "unit": run.strategy.unit, "evaluations": run.strategy.evaluations,
        "wall_time_s": round(wall, 1),
        "best_id": best["id"], "best_fitness": result.fitness, "stored_fitness": best.get("fitness"),
        "start_fitness": start_fitness(run_dir), **components, "distance_m": round(gait.distance_m, 4),
    }
    for b in behaviours:
        at = first[b.name]
        row[b.name] = b.shown_by(result.reason, gait) or bool(archive.get(f"{b.name}_elites"))
        row[f"{b.name}_first_tournament"] = None if at is None else at[0]
        row[f"{b.name}_first_evaluation"] = None if at is None else at[1]
    return {**row, **archive}


def _archive_columns(exp: Any, strategy: Any, behaviours: tuple[Behaviour, ...], ev: Any) -> dict[str, Any]:
    """A quality-diversity run's columns (a strategy with an archive of elites): its coverage and
    QD-score, and per behaviour how many elites show it, each replayed (a run shows a behaviour
    when its best or any elite does: the archive is what such a run finds)."""
    from evofarm.server.population import individual_record
    from evofarm.worker.replay import gait_of, replay

    elites = getattr(strategy, "elites", None)
    if elites is None:
        return {}
    out: dict[str, Any] = {"elites": len(elites), "coverage": round(strategy.coverage(), 4),
                           "qd_score": round(strategy.qd_score(), 4), **{f"{b.name}_elites": 0 for b in behaviours}}
    for elite in elites.values():
        r = replay(exp, individual_record(elite), ev)
        g = gait_of(exp, r)
        for b in behaviours:
            out[f"{b.name}_elites"] += b.shown_by(r.reason, g)
    return out


def start_fitness(run_dir: Path) -> float | None:
    """The best fitness of the first population: the last new best found before the strategy's
    first step (the grid's first evaluations of its cells, AFPO's generation 0)."""
    found = None
    path = run_dir / "bests.jsonl"
    for line in path.read_text().splitlines() if path.is_file() else ():
        rec = json.loads(line)
        if rec.get("at_tournament") != 0:
            break
        if rec.get("fitness") is not None:
            found = float(rec["fitness"])
    return found


def curve(run_dir: Path, end: int) -> list[tuple[int, float]]:
    """The run's best fitness so far against its steps, from its new bests (bests.jsonl), to
    step ``end`` (a step curve: each point holds until the next)."""
    path = run_dir / "bests.jsonl"
    points: list[tuple[int, float]] = []
    for line in path.read_text().splitlines() if path.is_file() else ():
        rec = json.loads(line)
        if rec.get("fitness") is not None and (not points or rec["fitness"] > points[-1][1]):
            if points:
                points.append((rec["at_tournament"], points[-1][1]))
            points.append((rec["at_tournament"], float(rec["fitness"])))
    if points and end > points[-1][0]:
        points.append((end, points[-1][1]))
    return points

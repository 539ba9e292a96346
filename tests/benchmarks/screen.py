"""A cheap screen of a CTRNN variant before any long run: what its random networks and their
first offspring do. For each experiment, N random genomes (the grid's first population is
drawn the same way) and one mutated child of each are simulated for the full 20 s with h_min
alone ending them (no circle-of-death: a robot that stands is not cut short). Counted: how many
keep the robot up 5 s and 20 s, how many oscillate (the gait analysis over the driven leg
servos' angles), how many step (each foot lifted at least twice while the other carries the
robot), how many shuffle (oscillating, no fall, 0.5 m or more); and the median and best of
the experiment's own fitness over them (its own criteria: the circle-of-death where it has
one). One JSON line per experiment.

The second half of a screen, 4 seeds x 500 tournaments of each variant, is a study:
`evofarm study studies/neural-walkers-screen.toml --workers 2` (its summary counts the bests
that oscillate, stay up 5 s, shuffle and walk).

Run: .venv/bin/python -m tests.benchmarks.screen EXPERIMENT [EXPERIMENT ...] [--genomes 200] [--seed 1] [--jobs 2]
     .venv/bin/python -m tests.benchmarks.screen --markdown SCREENS.jsonl   (their table)
"""

from __future__ import annotations

import argparse
import json
import statistics
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from evofarm.common import fitness as fit
from evofarm.common.experiment import Experiment, load_experiment
from evofarm.common.gait import steps
from evofarm.robots import catalog

_evaluators: dict = {}


def _pair(spec: str) -> tuple[Experiment, object, object]:
    """The experiment and this process' evaluators of it: the screen's (h_min alone) and its own."""
    from evofarm.worker.evaluation import Evaluator

    if spec not in _evaluators:
        exp = load_experiment(spec, catalog())
        free = Evaluator(replace(exp, fitness=replace(exp.fitness, cod_speed=0.0)))
        _evaluators[spec] = (exp, free, Evaluator(exp, world=free.world))
    return _evaluators[spec]


def behaviour(spec: str, values: np.ndarray) -> dict:
    """What one genome does in 20 s with h_min alone, and its fitness under the experiment's criteria."""
    from evofarm.worker.replay import gait_of

    exp, free, own = _pair(spec)
    result = free.evaluate(values, trace=True)
    tr = result.traces[0]
    gait = gait_of(exp, result)
    names = free.world.touch_names or free.world.contact_names
    touch = np.column_stack([tr.column(n) for n in names]) if names else None
    feet = steps(touch, exp.simulation.frame_s) if touch is not None else ()
    up_s = result.components[0].N * exp.simulation.frame_s
    fell = fit.FELL in result.reason
    return {"up_s": up_s, "fell": fell, "oscillating": gait.oscillating, "distance_m": gait.distance_m,
            "steps": feet, "fitness": own.evaluate(values).fitness}


def summary(rows: list[dict], frames_s: float) -> dict:
    def count(pred) -> int:
        return sum(1 for r in rows if pred(r))

    fitness = [r["fitness"] for r in rows]
    return {
        "genomes": len(rows),
        "up_5s": count(lambda r: r["up_s"] >= 5.0),
        "up_20s": count(lambda r: not r["fell"] and r["up_s"] >= frames_s - 1e-9),
        "oscillating": count(lambda r: r["oscillating"]),
        "stepping": count(lambda r: len(r["steps"]) > 1 and min(r["steps"]) >= 2),
        "shuffling": count(lambda r: r["oscillating"] and not r["fell"] and r["distance_m"] >= 0.5),
        "median_up_s": round(statistics.median(r["up_s"] for r in rows), 2),
        "fitness_median": round(statistics.median(fitness), 2),
        "fitness_max": round(max(fitness), 2),
    }


def screen(spec: str, genomes: int, seed: int, jobs: int) -> dict:
    from evofarm.server.runner import mutator_of

    exp = load_experiment(spec, catalog())
    rng = np.random.default_rng(seed)
    template, mutate = exp.template(), mutator_of(exp)
    parents = [template.random(rng) for _ in range(genomes)]
    children = [mutate(g, rng) for g in parents]
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as pool:
        first = list(pool.map(behaviour, [spec] * genomes, [g.values for g in parents], chunksize=4))
        second = list(pool.map(behaviour, [spec] * genomes, [g.values for g in children], chunksize=4))
    span = exp.simulation.frames * exp.simulation.frame_s
    return {"experiment": spec, "seed": seed, "random": summary(first, span),
            "offspring": summary(second, span)}


COLUMNS = ("up_5s", "up_20s", "oscillating", "stepping", "shuffling", "median_up_s", "fitness_median", "fitness_max")


def markdown(lines: list[dict]) -> str:
    """The screens' JSON lines as one table: random genomes / their offspring in each cell."""
    head = "| variant | " + " | ".join(c.replace("_", " ") for c in COLUMNS) + " |"
    out = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for line in lines:
        name = Path(line["experiment"]).stem
        cells = [f"{line['random'][c]} / {line['offspring'][c]}" for c in COLUMNS]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiments", nargs="*", help="preset names or TOML files")
    parser.add_argument("--genomes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--markdown", metavar="JSONL", help="print the table of a file of earlier screens' lines instead")
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown([json.loads(line) for line in Path(args.markdown).read_text().splitlines() if line.strip()]))
        return
    for spec in args.experiments:
        print(json.dumps(screen(spec, args.genomes, args.seed, args.jobs)), flush=True)


if __name__ == "__main__":
    main()

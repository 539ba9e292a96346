"""What filing a result in a map-elites archive costs the server, beside the grid tournament's
tell, side by side in one run: microseconds per result of the strategy alone (ask, tell and the
children it makes), over E16's genome layout and darwin-e16-me's archive (10 x 10 x 8 cells)
with random fitness and descriptors.

Run: .venv/bin/python -m tests.benchmarks.bench_archive [--results N] [--rounds R]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from evofarm.common.descriptors import Dim
from evofarm.common.experiment import load_experiment
from evofarm.robots import catalog
from evofarm.server.runner import mutator_of
from evofarm.server.selection import GridTournament, MapElites


def per_result_us(make, results: int) -> float:
    s = make()
    rng = np.random.default_rng(1)
    t0 = time.perf_counter()
    for _ in range(results):
        ind = s.ask()
        s.tell(ind.id, float(rng.random()), {"N": 640, "descriptors": [float(v) for v in rng.random(3)]})
    return 1e6 * (time.perf_counter() - t0) / results


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=int, default=5000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args(argv)
    exp = load_experiment("darwin-e16", catalog())
    t, m = exp.template(), mutator_of(exp)
    dims = [Dim("duty_r", 0.0, 1.0), Dim("duty_l", 0.0, 1.0), Dim("step_hz", 0.0, 4.0)]
    makers = {"grid-tournament": lambda: GridTournament(t, m, 7, 8, np.random.default_rng(3)),
              "map-elites": lambda: MapElites(t, m, 7, 8, np.random.default_rng(3), dims=dims, bins=(10, 10, 8))}
    per_result_us(makers["map-elites"], 200)  # ribs' first calls compile
    times = {name: [] for name in makers}
    for _ in range(args.rounds):
        for name, make in makers.items():
            times[name].append(per_result_us(make, args.results))
    grid, me = (statistics.median(times[n]) for n in makers)
    print(json.dumps({"results": args.results, "rounds": args.rounds, "grid_us_per_result": round(grid, 1),
                      "map_elites_us_per_result": round(me, 1), "map_elites_over_grid": round(me / grid, 2)}))


if __name__ == "__main__":
    main()

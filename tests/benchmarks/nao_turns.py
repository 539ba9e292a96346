"""Measurement: seed 000's curvilinear walk, the learnt CPG (nao-cpg) at several turning radii:
the distance, the path's curvature (`common.gait.turning`, degrees of heading per metre walked)
and the radius it walks; and a figure of the paths.

Run: .venv/bin/python -m tests.benchmarks.nao_turns [--radii 0 2 1 -1] [--out docs/figures/nao-cpg-paths.png]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from evofarm.common.experiment import load_experiment
from evofarm.common.gait import turning
from evofarm.robots import catalog
from evofarm.worker.evaluation import Evaluator

PERIOD_S = 0.76  # the teaching gait's: windows of a period take its sway out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radii", type=float, nargs="+", default=[0.0, 2.0, 1.0, -1.0])
    ap.add_argument("--preset", default="nao-cpg")
    ap.add_argument("--out", type=Path, default=Path("docs/figures/nao-cpg-paths.png"))
    args = ap.parse_args()
    base = load_experiment(args.preset, catalog())
    paths = {}
    print("| radius setting (m) | distance along the start heading (m) | curvature (deg/m) | radius walked (m) | end |")
    print("|---|---|---|---|---|")
    for radius in args.radii:
        exp = replace(base, adaptive_cpg=replace(base.adaptive_cpg, radius=radius))
        ev = Evaluator(exp)
        try:
            result = ev.evaluate(np.zeros(0), trace=True)
        finally:
            ev.close()
        tr = result.traces[0]
        xy = tr.rows[:, 2:4] - tr.rows[0, 2:4]
        k = turning(tr.column("time"), xy, PERIOD_S)
        walked = f"{180 / math.pi / k:.2f}" if k else "-"
        print(f"| {radius:g} | {result.fitness:.2f} | {k:.1f} | {walked} | {result.reason} |" if k is not None
              else f"| {radius:g} | {result.fitness:.2f} | - | - | {result.reason} |")
        paths[radius] = xy
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4.5))
    for radius, xy in paths.items():
        ax.plot(xy[:, 0], xy[:, 1], label="straight" if radius == 0 else f"radius {radius:g} m")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m), the start heading")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{args.preset}: the torso's path in 20 s")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

"""Prints docs/neural-walkers.md's table of the hidden-layer contrast on darwin-e16-far and its tests.

Rows: the runs of neural-walkers-hidden-runs.jsonl (each a finished run's row of `evofarm study
studies/neural-walkers-hidden-far.toml`), and the first 12 runs (seeds 1 and 2 of every layer,
seed 3 of H0 and H2), whose run directories were lost with a machine reset: their values are the
ones the table written when they finished determines (every 2- and 3-run group's median, minimum
and maximum), two distances known only to be at most 2.94 m. A median or a p-value that depends on
those two is printed as the range they allow. H5, the preset itself, walked in seeds 1-6 of the
ten-seed study (6 of 6); it enters the walker counts only.

    .venv/bin/python docs/neural-walkers-hidden-table.py
"""

import json
from itertools import product
from pathlib import Path

import numpy as np
from scipy.stats import fisher_exact, mannwhitneyu

from evofarm.study.stats import wilson

LAYERS = ["H0", "H2", "H3", "H4", "H10"]
SMALL, LARGE = ["H0", "H2", "H3"], ["H4", "H10"]
H5_WALKS, H5_RUNS = 6, 6
LOW_MAX = 2.94  # the two lost distances lie in [0, LOW_MAX]
# layer: (runs, walkers, walkers' first-walker tournaments, distances; None = a lost one)
FIRST_12 = {
    "H0": (3, 3, [45, 67, 148], [None, 2.94, 4.27]),
    "H2": (3, 3, [17, 64, 276], [None, 3.56, 4.26]),
    "H3": (2, 2, [47, 144], [2.10, 3.68]),
    "H4": (2, 2, [10, 378], [1.51, 2.49]),
    "H10": (2, 1, [248], [3.88, 0.19]),
}


def load() -> dict[str, dict]:
    rows = [json.loads(line) for line in (Path(__file__).parent / "neural-walkers-hidden-runs.jsonl").read_text().splitlines()]
    layers = {}
    for h in LAYERS:
        runs, walks, first, dist = FIRST_12[h]
        mine = [r for r in rows if r["experiment"] == h]
        layers[h] = {"runs": runs + len(mine), "walks": walks + sum(bool(r["walks"]) for r in mine),
                     "first": first + [r["walks_first_tournament"] for r in mine if r["walks"]],
                     "dist": dist + [r["distance_m"] for r in mine]}
    return layers


def fillings(values: list, others: list[float] = ()):
    """The values with each lost one set to each end of [0, LOW_MAX] and to just either side of
    each of `others` within it: every order of them among the rest, so every median and rank."""
    lost = [i for i, v in enumerate(values) if v is None]
    known = [v for v in [*values, *others] if v is not None and v <= LOW_MAX]
    candidates = sorted({0.0, LOW_MAX, *(v + e for v in known for e in (-1e-6, 1e-6))})
    for fill in product([c for c in candidates if 0.0 <= c <= LOW_MAX], repeat=len(lost)):
        out = list(values)
        for i, v in zip(lost, fill):
            out[i] = float(v)
        yield out


def span(numbers: list[float], spec: str) -> str:
    """The range of the numbers in the format spec, one number when both ends print alike."""
    lo, hi = f"{min(numbers):{spec}}", f"{max(numbers):{spec}}"
    return lo if lo == hi else f"{lo}-{hi}"


def pool(group: list[dict]) -> dict:
    """Layers' runs as one: counts added, values joined."""
    return {"runs": sum(g["runs"] for g in group), "walks": sum(g["walks"] for g in group),
            "first": sorted(sum((g["first"] for g in group), [])), "dist": sum((g["dist"] for g in group), [])}


def counted(name: str, walks: int, runs: int) -> str:
    low, high = wilson(walks, runs)
    return f"| {name} | {runs} | {walks}/{runs} [{low:.2f}, {high:.2f}] |"


def row(name: str, g: dict) -> str:
    median = span([float(np.median(d)) for d in fillings(g["dist"])], ".2f")
    top = max(d for d in g["dist"] if d is not None)
    return (f"{counted(name, g['walks'], g['runs'])} {median} / {top:.2f} | "
            f"{np.median(g['first']):.0f} [{g['first'][0]}, {g['first'][-1]}] |")


def main() -> None:
    layers = load()
    small, large = pool([layers[h] for h in SMALL]), pool([layers[h] for h in LARGE])
    print("| hidden neurons | runs | walks [95 % Wilson] | distance median / max (m) | first walker: tournament median [min, max] |")
    print("|---|---|---|---|---|")
    for h in LAYERS:
        print(row(h, pool([layers[h]])))
    print(row("**H <= 3**", small))
    print(row("**H >= 4** (H4, H10)", large))
    kl5, nl5 = large["walks"] + H5_WALKS, large["runs"] + H5_RUNS
    label = f"**H >= 4** with H5's {H5_WALKS}/{H5_RUNS}"
    print(f"{counted(label, kl5, nl5)} | |")
    ks, ns, kl, nl = small["walks"], small["runs"], large["walks"], large["runs"]
    print(f"\n- Fisher's test on walkers, H <= 3 against H4 and H10: p = {fisher_exact([[ks, ns - ks], [kl, nl - kl]]).pvalue:.2g}; "
          f"with H5: p = {fisher_exact([[ks, ns - ks], [kl5, nl5 - kl5]]).pvalue:.2g}")
    print(f"- Mann-Whitney on the first walker's tournament, H <= 3 against H4 and H10: p = "
          f"{mannwhitneyu(small['first'], large['first']).pvalue:.2g}")
    ps = [mannwhitneyu(d, large["dist"]).pvalue for d in fillings(small["dist"], large["dist"])]
    print(f"- Mann-Whitney on distance, H <= 3 against H4 and H10: p = {span(ps, '.2g')}")


if __name__ == "__main__":
    main()

"""Provides the study's figures (PNG): best fitness per experiment as box plots, each
behaviour's rate with its Wilson interval, and the median of the runs' max-fitness curves with
the quartile band, per experiment."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .stats import per_experiment


def write_figures(out: Path, rows: list[dict[str, Any]], curves: dict[str, list[list[tuple[int, float]]]],
                  experiments: list[str], behaviours: list[str], unit: str) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    fig, ax = plt.subplots(figsize=(1.2 * len(experiments) + 2, 4))
    data = [[r["best_fitness"] for r in rows if r["experiment"] == e] or [np.nan] for e in experiments]
    ax.boxplot(data, tick_labels=experiments)
    for i, d in enumerate(data, 1):
        ax.plot(np.full(len(d), i), d, "o", alpha=0.5, color="tab:blue")
    ax.set_ylabel("best fitness")
    ax.set_title("best fitness per run")
    written.append(_save(fig, out / "best_fitness.png"))

    summary = per_experiment(rows, experiments, behaviours)
    fig, ax = plt.subplots(figsize=(1.2 * len(experiments) * max(1, len(behaviours)) + 2, 4))
    width = 0.8 / max(1, len(behaviours))
    for j, b in enumerate(behaviours):
        x = np.arange(len(experiments)) + j * width
        rate = [e[b] / e["runs"] if e["runs"] else 0.0 for e in summary]
        low = [r - e[f"{b}_ci"][0] for r, e in zip(rate, summary)]
        high = [e[f"{b}_ci"][1] - r for r, e in zip(rate, summary)]
        ax.bar(x, rate, width, yerr=[low, high], capsize=4, label=b)
    ax.set_xticks(np.arange(len(experiments)) + width * (len(behaviours) - 1) / 2, experiments)
    ax.set_ylim(0, 1)
    ax.set_ylabel("fraction of runs (95 % Wilson interval)")
    ax.legend()
    written.append(_save(fig, out / "behaviours.png"))

    fig, ax = plt.subplots(figsize=(7, 4))
    for e in experiments:
        runs = [c for c in curves.get(e, []) if c]
        if not runs:
            continue
        end = min(c[-1][0] for c in runs)
        grid = np.linspace(0, end, 200)
        ys = np.array([np.interp(grid, [s for s, _ in c], [f for _, f in c]) for c in runs])
        q1, med, q3 = np.percentile(ys, [25, 50, 75], axis=0)
        ax.plot(grid, med, label=f"{e} (median of {len(runs)})")
        ax.fill_between(grid, q1, q3, alpha=0.25)
    ax.set_xlabel(unit)
    ax.set_ylabel("best fitness so far (median, quartile band)")
    if ax.lines:
        ax.legend()
    written.append(_save(fig, out / "fitness_curves.png"))
    return written


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)
    return path

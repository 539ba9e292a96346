"""Provides the study's statistics over its runs' rows: per experiment the runs, each
behaviour's count with a 95 % Wilson interval, the best fitness' median and quartiles, the best
distance; between each pair of experiments Mann-Whitney U on best fitness and on each further
column the study compares (two-sided, Holm-Bonferroni over the pairs) and Fisher's exact test on
each behaviour's counts. The tests are scipy's; only Holm's step-down adjustment of their
p-values is computed here."""

from __future__ import annotations

from itertools import combinations
from typing import Any

import numpy as np


def wilson(k: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of k successes in n trials."""
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def holm(p: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values, in the order given (step-down, kept monotone, at most 1)."""
    order = sorted(range(len(p)), key=lambda i: p[i])
    adjusted, running = [0.0] * len(p), 0.0
    for rank, i in enumerate(order):
        running = max(running, (len(p) - rank) * p[i])
        adjusted[i] = min(1.0, running)
    return adjusted


def per_experiment(rows: list[dict[str, Any]], experiments: list[str], behaviours: list[str]) -> list[dict[str, Any]]:
    out = []
    for name in experiments:
        mine = [r for r in rows if r["experiment"] == name]
        fitness = np.array([r["best_fitness"] for r in mine], dtype=float)
        distance = np.array([r["distance_m"] for r in mine], dtype=float)
        entry: dict[str, Any] = {"experiment": name, "runs": len(mine)}
        if mine:
            q1, med, q3 = np.percentile(fitness, [25, 50, 75])
            entry.update(fitness_median=float(med), fitness_q1=float(q1), fitness_q3=float(q3),
                         fitness_max=float(fitness.max()), distance_median=float(np.median(distance)),
                         distance_max=float(distance.max()))
        for b in behaviours:
            k = sum(bool(r[b]) for r in mine)
            entry[b] = k
            entry[f"{b}_ci"] = wilson(k, len(mine)) if mine else (0.0, 1.0)
        out.append(entry)
    return out


def values(rows: list[dict[str, Any]], experiment: str, column: str) -> list[float]:
    """An experiment's runs' values of a column (runs without one left out)."""
    return [float(r[column]) for r in rows if r["experiment"] == experiment and r.get(column) not in (None, "")]


def mann_whitney(rows: list[dict[str, Any]], experiments: list[str], column: str = "best_fitness") -> list[dict[str, Any]]:
    """Each pair of experiments with values of the column: U, its p (two-sided) and the p
    adjusted by Holm over the pairs."""
    from scipy.stats import mannwhitneyu

    by = {e: values(rows, e, column) for e in experiments}
    out = []
    for a, b in combinations(experiments, 2):
        if by[a] and by[b]:
            u = mannwhitneyu(by[a], by[b], alternative="two-sided")
            out.append({"a": a, "b": b, "U": float(u.statistic), "p": float(u.pvalue)})
    for entry, adjusted in zip(out, holm([e["p"] for e in out])):
        entry["p_holm"] = adjusted
    return out


def pairwise(rows: list[dict[str, Any]], experiments: list[str], behaviours: list[str]) -> list[dict[str, Any]]:
    """Each pair of experiments with at least one run each: best fitness' U, its p and Holm's
    adjusted p; Fisher's odds ratio and p for each behaviour."""
    from scipy.stats import fisher_exact

    out = mann_whitney(rows, experiments)
    for entry in out:
        a, b = ([r for r in rows if r["experiment"] == x] for x in (entry["a"], entry["b"]))
        for beh in behaviours:
            ka, kb = sum(bool(r[beh]) for r in a), sum(bool(r[beh]) for r in b)
            odds, p = fisher_exact([[ka, len(a) - ka], [kb, len(b) - kb]])
            entry[f"{beh}_odds"], entry[f"{beh}_p"] = float(odds), float(p)
    return out


def summary_markdown(title: str, rows: list[dict[str, Any]], experiments: list[str], behaviours: list[str],
                     planned: int, groups: tuple[tuple[str, tuple[str, ...]], ...] = (),
                     compare: tuple[str, ...] = ()) -> str:
    """summary.md: the per-experiment table and the pairwise tests, each further column
    compared as best fitness is, then the same for the groups of experiments (their runs
    pooled), if any."""
    lines = [f"# Study {title}", "", f"{len(rows)} of {planned} runs finished.", ""]
    lines += _tables(rows, experiments, behaviours, compare)
    if groups:
        pooled = [{**r, "experiment": g} for g, members in groups for r in rows if r["experiment"] in members]
        lines += ["", "## Groups", "", "; ".join(f"{g}: {', '.join(m)}" for g, m in groups), ""]
        lines += _tables(pooled, [g for g, _ in groups], behaviours, compare)
    return "\n".join(lines) + "\n"


def _compared(rows: list[dict[str, Any]], experiments: list[str], column: str) -> list[str]:
    """A column's median and quartiles per experiment, and its Mann-Whitney tests."""
    lines = ["", f"{column}: median [Q1, Q3] and max; Mann-Whitney U (two-sided), p adjusted by Holm over the pairs.", ""]
    if not any(values(rows, e, column) for e in experiments):
        return lines[:2] + ["", f"(no finished run's row has {column})"]
    lines += ["| experiment | runs | median [Q1, Q3] | max |", "|---|---|---|---|"]
    for e in experiments:
        v = values(rows, e, column)
        q1, med, q3 = np.percentile(v, [25, 50, 75]) if v else (np.nan,) * 3
        lines.append(f"| {e} | {len(v)} | {med:.3g} [{q1:.3g}, {q3:.3g}] | {max(v, default=np.nan):.3g} |")
    pairs = mann_whitney(rows, experiments, column)
    if pairs:
        lines += ["", "| a | b | U | p | p (Holm) |", "|---|---|---|---|---|"]
        lines += [f"| {p['a']} | {p['b']} | {p['U']:.1f} | {p['p']:.4g} | {p['p_holm']:.4g} |" for p in pairs]
    return lines


def _tables(rows: list[dict[str, Any]], experiments: list[str], behaviours: list[str],
            compare: tuple[str, ...] = ()) -> list[str]:
    lines: list[str] = []
    head = ["experiment", "runs", *[f"{b} (95 % Wilson)" for b in behaviours],
            "best fitness median [Q1, Q3]", "max", "distance median / max (m)"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in per_experiment(rows, experiments, behaviours):
        cells = [e["experiment"], str(e["runs"])]
        cells += [f"{e[b]}/{e['runs']} [{e[f'{b}_ci'][0]:.2f}, {e[f'{b}_ci'][1]:.2f}]" for b in behaviours]
        if e["runs"]:
            cells += [f"{e['fitness_median']:.2f} [{e['fitness_q1']:.2f}, {e['fitness_q3']:.2f}]",
                      f"{e['fitness_max']:.2f}", f"{e['distance_median']:.2f} / {e['distance_max']:.2f}"]
        else:
            cells += ["-", "-", "-"]
        lines.append("| " + " | ".join(cells) + " |")
    pairs = pairwise(rows, experiments, behaviours)
    if pairs:
        lines += ["", "Best fitness, Mann-Whitney U (two-sided), p adjusted by Holm-Bonferroni over "
                  f"{len(pairs)} pair(s); behaviours, Fisher's exact test (two-sided).", ""]
        head = ["a", "b", "U", "p", "p (Holm)", *[f"{b}: odds ratio, p" for b in behaviours]]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for p in pairs:
            cells = [p["a"], p["b"], f"{p['U']:.1f}", f"{p['p']:.4g}", f"{p['p_holm']:.4g}"]
            cells += [f"{p[f'{b}_odds']:.3g}, {p[f'{b}_p']:.4g}" for b in behaviours]
            lines.append("| " + " | ".join(cells) + " |")
    for column in compare:
        lines += _compared(rows, experiments, column)
    return lines

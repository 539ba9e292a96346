"""Provides the study's statistics over its runs' rows: per experiment the runs, each
behaviour's count with a 95 % Wilson interval, the best fitness' median and quartiles, the best
distance; between each pair of experiments Mann-Whitney U on best fitness (two-sided, Holm-
Bonferroni over the pairs) and Fisher's exact test on each behaviour's counts. The tests are
scipy's; only Holm's step-down adjustment of their p-values is computed here."""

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


def pairwise(rows: list[dict[str, Any]], experiments: list[str], behaviours: list[str]) -> list[dict[str, Any]]:
    """Each pair of experiments with at least one run each: U, its p and Holm's adjusted p;
    Fisher's odds ratio and p for each behaviour."""
    from scipy.stats import fisher_exact, mannwhitneyu

    by = {e: [r for r in rows if r["experiment"] == e] for e in experiments}
    pairs = [(a, b) for a, b in combinations(experiments, 2) if by[a] and by[b]]
    out = []
    for a, b in pairs:
        fa = [r["best_fitness"] for r in by[a]]
        fb = [r["best_fitness"] for r in by[b]]
        u = mannwhitneyu(fa, fb, alternative="two-sided")
        entry: dict[str, Any] = {"a": a, "b": b, "U": float(u.statistic), "p": float(u.pvalue)}
        for beh in behaviours:
            ka, kb = sum(bool(r[beh]) for r in by[a]), sum(bool(r[beh]) for r in by[b])
            odds, p = fisher_exact([[ka, len(fa) - ka], [kb, len(fb) - kb]])
            entry[f"{beh}_odds"], entry[f"{beh}_p"] = float(odds), float(p)
        out.append(entry)
    for entry, adjusted in zip(out, holm([e["p"] for e in out])):
        entry["p_holm"] = adjusted
    return out


def summary_markdown(title: str, rows: list[dict[str, Any]], experiments: list[str], behaviours: list[str],
                     planned: int, groups: tuple[tuple[str, tuple[str, ...]], ...] = ()) -> str:
    """summary.md: the per-experiment table and the pairwise tests, then the same for the
    groups of experiments (their runs pooled), if any."""
    lines = [f"# Study {title}", "", f"{len(rows)} of {planned} runs finished.", ""]
    lines += _tables(rows, experiments, behaviours)
    if groups:
        pooled = [{**r, "experiment": g} for g, members in groups for r in rows if r["experiment"] in members]
        lines += ["", "## Groups", "", "; ".join(f"{g}: {', '.join(m)}" for g, m in groups), ""]
        lines += _tables(pooled, [g for g, _ in groups], behaviours)
    return "\n".join(lines) + "\n"


def _tables(rows: list[dict[str, Any]], experiments: list[str], behaviours: list[str]) -> list[str]:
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
    return lines

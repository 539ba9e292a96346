"""Provides age-fitness Pareto optimisation (AFPO; Schmidt and Lipson 2011; seed 003, 2.4).

A population of N (``rows x cols``) survives each generation; every survivor makes one mutated
child and one random newcomer joins, so a generation evaluates N + 1 individuals, handed out one
at a time across the workers. When all are evaluated the generation is selected: of the 2N + 1,
the N on the best Pareto fronts survive. AFPO's objectives are age (minimised: generations since
the individual's lineage began; a child inherits its parent's, a newcomer starts at 0) and the
fitness (maximised); with ``evolution.objectives`` named, the fronts are of those components of
the results instead, all maximised (the seed's bi-objective search on f_r and f_e), a newcomer
still joining each generation.

Decisions where the seed is silent: the first generation is 2N + 1 random individuals; the last
front that does not fit whole keeps its members of highest fitness (then youngest, then lowest
id), so selection draws nothing from the RNG; mutation is the experiment's (the [evolution]
section's operator). A failed evaluation ranks below every fitness.

Cells 0..N-1 hold the survivors, best front first; cells N..2N the children of the generation
(cell N + i the child of survivor i) and, last, the newcomer. The dashboard shows them as a
list with each one's age and Pareto rank.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from evofarm.common.genome import GenomeTemplate

from ..population import Individual
from .base import CellPopulation, Mutator, Offspring, ProgressRow, Step, TellOutcome


def dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether point a dominates b, every coordinate maximised."""
    return all(x >= y for x, y in zip(a, b)) and any(x > y for x, y in zip(a, b))


def pareto_fronts(points: Sequence[Sequence[float]]) -> list[list[int]]:
    """Indices of the points by non-dominated front (first the front no point dominates),
    each front in index order; every coordinate maximised."""
    n = len(points)
    dominated_by = [0] * n
    dominating: list[list[int]] = [[] for _ in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            if dominates(points[i], points[j]):
                dominating[i].append(j)
                dominated_by[j] += 1
            elif dominates(points[j], points[i]):
                dominating[j].append(i)
                dominated_by[i] += 1
    fronts, current = [], [i for i in range(n) if dominated_by[i] == 0]
    while current:
        fronts.append(sorted(current))
        nxt = []
        for i in current:
            for j in dominating[i]:
                dominated_by[j] -= 1
                if dominated_by[j] == 0:
                    nxt.append(j)
        current = nxt
    return fronts


class AgeFitnessPareto(CellPopulation):
    """AFPO (see the module). ``objectives``: result components to maximise instead of (age, fitness)."""

    unit = "generations"
    step_kind = "generation"
    layout = "list"
    options = ("objectives",)

    def __init__(self, template: GenomeTemplate, mutator: Mutator, rows: int, cols: int, rng: np.random.Generator,
                 objectives: tuple[str, ...] = ()):
        self.size = rows * cols
        super().__init__(template, mutator, 2 * self.size + 1, 1, rng)
        self.objectives = tuple(objectives)
        self._lineage = {ind.id: 0 for ind in self._cells}  # the generation each one's lineage began
        self._ranks: tuple[int, dict[int, int]] | None = None  # (evaluations, id -> front) of the last view

    def age(self, ind: Individual) -> int:
        return self.steps - self._lineage[ind.id]

    def point(self, ind: Individual) -> tuple[float, ...]:
        """What the fronts compare, every coordinate maximised (age negated)."""
        low = float("-inf")
        if self.objectives:
            if ind.failed or ind.fitness is None:
                return tuple(low for _ in self.objectives)
            return tuple(float(ind.details.get(k, low)) for k in self.objectives)
        return (-float(self.age(ind)), ind.rank_value)

    def after_evaluation(self, ind: Individual, outcome: TellOutcome) -> None:
        if self.line.busy() or not all(c.evaluated for c in self._cells):
            return
        everyone = list(self._cells)
        fronts = pareto_fronts([self.point(c) for c in everyone])
        survivors: list[Individual] = []
        for front in fronts:
            members = [everyone[i] for i in front]
            if len(survivors) + len(members) > self.size:
                members.sort(key=lambda c: (-c.rank_value, self.age(c), c.id))
                members = members[: self.size - len(survivors)]
            survivors += members
            if len(survivors) == self.size:
                break
        self.steps += 1
        children = self.offspring_of(survivors)
        for s, child in zip(survivors, children):
            self._lineage[child.id] = self._lineage[s.id]
        newcomer = Individual(self.next_id, self.template.random(self.rng), (), self.steps)
        self._lineage[newcomer.id] = self.steps
        self.next_id += 1
        children.append(newcomer)
        self._cells = survivors + children
        self._cell_of = {c.id: i for i, c in enumerate(self._cells)}
        self._lineage = {c.id: self._lineage[c.id] for c in self._cells}
        self.line.join(c.id for c in children)
        offspring = tuple(Offspring(c.id, self.size + k, c.parents[0] if c.parents else None, c.genome)
                          for k, c in enumerate(children))
        outcome.steps.append(Step("generation", self.steps, tuple(range(len(self._cells))), offspring,
                                  (("survivors", [s.id for s in survivors]),)))
        outcome.progress.append(self.progress())

    def progress(self) -> ProgressRow:
        values = [c.fitness for c in self._cells[: self.size] if c.fitness is not None]
        return ProgressRow(self.steps, self.evaluations, max(values) if values else None,
                           float(np.mean(values)) if values else None)

    def view_fields(self, ind: Individual) -> dict[str, Any]:
        """Its age in generations and its Pareto rank (1: the front) among the evaluated."""
        if self._ranks is None or self._ranks[0] != self.evaluations:
            done = [c for c in self._cells if c.evaluated]
            ranks = {done[i].id: k + 1 for k, front in enumerate(pareto_fronts([self.point(c) for c in done]))
                     for i in front}
            self._ranks = (self.evaluations, ranks)
        rank = self._ranks[1].get(ind.id)
        return {"age": self.age(ind), **({"rank": rank} if rank is not None else {})}

    def extra_state(self) -> dict[str, Any]:
        return {"size": self.size, "objectives": list(self.objectives),
                "lineage": [[i, g] for i, g in sorted(self._lineage.items())]}

    def restore_extra(self, state: dict[str, Any]) -> None:
        self.size = state["size"]
        self.objectives = tuple(state["objectives"])
        self._lineage = {i: g for i, g in state["lineage"]}
        self._ranks = None

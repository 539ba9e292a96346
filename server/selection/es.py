"""Provides the (mu/rho + lambda) evolution strategy with self-adapted step sizes (seed 001,
section 4.1, Algorithm 1), and its comma variant.

mu parents (``rows x cols``) and lambda offspring (``evolution.offspring``) are the population.
Each offspring mixes rho parents drawn at random ("random marriage", ``evolution.mix``):
intermediate recombination, the mean of their values and of their step sizes; then each step
size is multiplied by ``exp(tau N(0, 1))`` (drawn per parameter: the seed's "uniform between 0
and 1" would only let a step grow) and each value moves by ``N(0, sigma)``, clipped to its range
(the range keeps parameters positive). When a generation's offspring are in, the mu best of
parents and offspring (plus) or of the offspring alone (comma) are the next parents.

The first offspring are drawn from the first parents at once (drawing them needs no fitness),
so the first generation evaluates mu + lambda and every later one lambda: mu + g lambda in all,
handed out one at a time. The parents start uniform in the ranges, all at the controller's
start genome (``evolution.init = "start"``: the seed's Table 1) or around it ("around"), each step size at
``evolution.initial_sigma``. The population is shown as a list, parents first, with each one's
mean step size.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from evofarm.common.genome import GenomeTemplate

from ..population import Individual
from .base import CellPopulation, Mutator, Offspring, ProgressRow, Step, TellOutcome


class EvolutionStrategy(CellPopulation):
    unit = "generations"
    step_kind = "generation"
    layout = "list"
    options = ("offspring", "mix", "selection", "tau", "initial_sigma", "init", "spread")

    def __init__(self, template: GenomeTemplate, mutator: Mutator, rows: int, cols: int, rng: np.random.Generator,
                 offspring: int = 100, mix: int = 2, selection: str = "plus", tau: float = 1.0,
                 initial_sigma: float = 1.0, init: str = "random", spread: float = 0.1,
                 first=None):
        self.mu, self.lam, self.rho = rows * cols, offspring, min(mix, rows * cols)
        self.selection, self.tau = selection, tau
        super().__init__(template, mutator, self.mu + self.lam, 1, rng, init, spread, seeded=self.mu, first=first)
        n = len(template)
        self._sigma = {ind.id: np.full(n, float(initial_sigma)) for ind in self._cells[: self.mu]}
        children = self._offspring(self._cells[: self.mu])
        for k, child in enumerate(children):
            old = self._cells[self.mu + k]
            del self._cell_of[old.id]
            self.line.waiting.remove(old.id)
            self._cells[self.mu + k] = child
            self._cell_of[child.id] = self.mu + k
            self.line.join((child.id,))

    def _offspring(self, parents: list[Individual]) -> list[Individual]:
        """lambda children of random marriages of rho parents, mutated with self-adapted steps."""
        t = self.template
        free = t.mutable
        out = []
        for _ in range(self.lam):
            chosen = self.rng.choice(len(parents), size=self.rho, replace=False)
            values = np.mean([parents[i].genome.values for i in chosen], axis=0)
            sigma = np.mean([self._sigma[parents[i].id] for i in chosen], axis=0)
            sigma = sigma * np.exp(self.tau * self.rng.standard_normal(len(sigma)))
            moved = values + sigma * self.rng.standard_normal(len(values))
            values = np.where(free, np.clip(moved, t.lo, t.hi), values)
            child = Individual(self.next_id, t.make(values), tuple(int(parents[i].id) for i in chosen), self.steps)
            self._sigma[child.id] = sigma
            self.next_id += 1
            out.append(child)
        return out

    def after_evaluation(self, ind: Individual, outcome: TellOutcome) -> None:
        if self.line.busy() or not all(c.evaluated for c in self._cells):
            return
        pool = self._cells if self.selection == "plus" else self._cells[self.mu :]
        parents = sorted(pool, key=lambda c: (-c.rank_value, c.id))[: self.mu]
        self.steps += 1
        children = self._offspring(parents)
        self._cells = parents + children
        self._cell_of = {c.id: i for i, c in enumerate(self._cells)}
        self._sigma = {c.id: self._sigma[c.id] for c in self._cells}
        self.line.join(c.id for c in children)
        offspring = tuple(Offspring(c.id, self.mu + k, c.parents[0], c.genome) for k, c in enumerate(children))
        outcome.steps.append(Step("generation", self.steps, tuple(range(len(self._cells))), offspring,
                                  (("parents", [p.id for p in parents]),)))
        outcome.progress.append(self.progress())

    def progress(self) -> ProgressRow:
        values = [c.fitness for c in self._cells[: self.mu] if c.fitness is not None]
        return ProgressRow(self.steps, self.evaluations, max(values) if values else None,
                           float(np.mean(values)) if values else None)

    def view_fields(self, ind: Individual) -> dict[str, Any]:
        """Parent or offspring, and its mean step size."""
        role = "parent" if self._cell_of.get(ind.id, self.mu) < self.mu else "offspring"
        return {"role": role, "sigma": float(np.mean(self._sigma[ind.id]))}

    def extra_state(self) -> dict[str, Any]:
        return {"mu": self.mu, "lambda": self.lam, "rho": self.rho, "selection": self.selection, "tau": self.tau,
                "sigma": [[i, s.tolist()] for i, s in sorted(self._sigma.items())]}

    def restore_extra(self, state: dict[str, Any]) -> None:
        self.mu, self.lam, self.rho = state["mu"], state["lambda"], state["rho"]
        self.selection, self.tau = state["selection"], state["tau"]
        self._sigma = {i: np.array(s, dtype=np.float64) for i, s in state["sigma"]}

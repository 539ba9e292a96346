"""Provides random search: every individual a fresh random genome, the best so far kept.

The baseline every evolutionary result should be compared with: the same evaluations spent
on genomes drawn uniformly in the layout's ranges, with no selection and no mutation. Its
``rows x cols`` cells hold the candidates of the moment (the first ones are the grid's initial
population for the same seed); each result's cell gets the next random candidate at once (a
*draw*, journaled like a tournament), so the farm always has work. The progress curve gives
the best so far and the mean of the last population-size results.
"""

from __future__ import annotations

from collections import deque
from typing import Any

from ..population import Individual
from .base import CellPopulation, ProgressRow, Step, TellOutcome


class RandomSearch(CellPopulation):
    unit = "draws"
    step_kind = "draw"
    layout = "list"  # the cells are the candidates of the moment: no neighbours

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._recent: deque[float] = deque(maxlen=len(self._cells))  # fitness of the last results

    def after_evaluation(self, ind: Individual, outcome: TellOutcome) -> None:
        if ind.fitness is not None:
            self._recent.append(ind.fitness)
        cell = self.cell_of(ind.id)
        self.steps += 1
        child = Individual(self.next_id, self.template.random(self.rng), (), self.steps)
        self.next_id += 1
        outcome.steps.append(Step("draw", self.steps, (cell,), (self.place(cell, child),)))
        self.progress_point(outcome)

    def progress(self) -> ProgressRow:
        best = None if self.best is None or self.best.fitness is None else self.best.fitness
        mean = sum(self._recent) / len(self._recent) if self._recent else None
        return ProgressRow(self.steps, self.evaluations, best, mean)

    def extra_state(self) -> dict[str, Any]:
        return {"recent": list(self._recent)}

    def restore_extra(self, state: dict[str, Any]) -> None:
        self._recent = deque(state["recent"], maxlen=len(self._cells))

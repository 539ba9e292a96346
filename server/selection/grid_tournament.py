"""Provides the local 2x2 tournament selection on a toroidal grid (seed 002, section 3.2.4).

As soon as all four individuals of some window have a fitness, a tournament is held there: the
two fittest survive with their fitness (ties broken by the seeded RNG), and each of the two
losers is replaced by a mutated offspring of one winner, which becomes pending. When several
windows are ready, the seeded RNG picks among them. There are no generations. The same seed
and the same sequence of results give the same population.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from evofarm.common.genome import GenomeTemplate

from ..population import Grid, Individual
from .base import CellPopulation, Mutator, Step, TellOutcome


class GridTournament(CellPopulation):
    """The grid population under local tournament selection.

    Args:
        template: the genome layout; initial genomes are uniform in its ranges (or, with
            ``init``, at or around its start genome, or ``first``: `CellPopulation`).
        mutator: makes an offspring genome from a winner's genome.
        rows, cols: grid size (7 x 8 in the seed).
        rng: the only source of randomness.
    """

    unit = "tournaments"
    step_kind = "tournament"

    options = ("init", "spread")

    def __init__(self, template: GenomeTemplate, mutator: Mutator, rows: int, cols: int, rng: np.random.Generator,
                 init: str = "random", spread: float = 0.1, first=None):
        super().__init__(template, mutator, rows, cols, rng, init, spread, first=first)
        self.grid = Grid(rows, cols, self._cells)

    @property
    def tournaments(self) -> int:
        return self.steps

    def after_evaluation(self, ind: Individual, outcome: TellOutcome) -> None:
        grid = self.grid
        ready = sorted([a for a in grid.windows_of(self.cell_of(ind.id)) if grid.window_ready(a)])
        while ready:
            # integers(1) draws nothing (numpy returns the low end): skipping it keeps the stream
            anchor = ready.pop(int(self.rng.integers(len(ready))) if len(ready) > 1 else 0)
            step = self._tournament(anchor)
            outcome.steps.append(step)
            replaced = {o.cell for o in step.offspring}
            ready = [a for a in ready if not replaced.intersection(grid.window(a))]
            self.progress_point(outcome)

    def _tournament(self, anchor: int) -> Step:
        grid = self.grid
        cells = grid.window(anchor)
        ties = self.rng.random(len(cells))  # drawn every time, so the RNG stream never depends on ties
        order = sorted(range(len(cells)), key=lambda k: (grid.cells[cells[k]].rank_value, ties[k]), reverse=True)
        winners = [grid.cells[cells[k]] for k in order[:2]]
        loser_cells = [cells[k] for k in order[2:]]
        losers = [grid.cells[c].id for c in loser_cells]
        self.steps += 1
        offspring = [self.place(cell, child) for cell, child in zip(loser_cells, self.offspring_of(winners))]
        return Step("tournament", self.steps, cells, tuple(offspring), (
            ("anchor", anchor), ("winners", [winners[0].id, winners[1].id]), ("losers", losers)))

    def restore_extra(self, state: dict[str, Any]) -> None:
        self.grid = Grid(self.rows, self.cols, self._cells)

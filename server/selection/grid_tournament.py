"""Provides the local 2x2 tournament selection on a toroidal grid (seed 002, section 3.2.4).

As soon as all four individuals of some window have a fitness, a tournament is held there: the
two fittest survive with their fitness (ties broken by the seeded RNG), and each of the two
losers is replaced by a mutated offspring of one winner, which becomes pending. When several
windows are ready, the seeded RNG picks among them. There are no generations.

The strategy is pure ask/tell: `ask` hands out the next individual to evaluate, `tell` takes
its fitness and holds whatever tournaments became possible. It never touches a clock, a thread
or a network, so the same seed and the same sequence of results give the same population.
"""

from __future__ import annotations

import math
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Iterator, Protocol, Sequence

import numpy as np

from evofarm.common.genome import Genome, GenomeTemplate, unpack_values, values_text

from ..population import Grid, Individual


class Mutator(Protocol):
    """Makes offspring genomes: ``draw(parents, rng)`` takes from ``rng`` what calls one per
    parent would, and returns the children and a list of what it drew; ``make(drawn)``
    computes the children's values of what one or more draws drew (see `GridTournament.deferring`)."""

    def draw(self, parents: Sequence[Genome], rng: np.random.Generator) -> tuple[list[Genome], list[Any]]: ...

    def make(self, drawn: Sequence[Any]) -> None: ...


@dataclass(frozen=True)
class Offspring:
    id: int
    cell: int
    parent: int
    genome: Genome


@dataclass(frozen=True)
class TournamentRecord:
    """What one tournament did: enough to redo it exactly (the journal stores it)."""

    number: int
    anchor: int
    winners: tuple[int, int]
    losers: tuple[int, int]
    offspring: tuple[Offspring, Offspring]


@dataclass(frozen=True)
class ProgressRow:
    """One point of the progress curve (Figure 5.3), recorded every grid-size tournaments."""

    tournaments: int
    evaluations: int
    max_fitness: float | None
    mean_fitness: float | None


@dataclass
class TellOutcome:
    tournaments: list[TournamentRecord] = field(default_factory=list)
    progress: list[ProgressRow] = field(default_factory=list)
    new_best: bool = False


class GridTournament:
    """The grid population under local tournament selection.

    Args:
        template: the genome layout; initial genomes are uniform in its ranges.
        mutator: makes an offspring genome from a winner's genome.
        rows, cols: grid size (7 x 8 in the seed).
        rng: the only source of randomness.
    """

    def __init__(self, template: GenomeTemplate, mutator: Mutator, rows: int, cols: int, rng: np.random.Generator):
        self.template = template
        self.mutator = mutator
        self.rng = rng
        self.grid = Grid(rows, cols, [Individual(i, template.random(rng)) for i in range(rows * cols)])
        self.next_id = rows * cols
        self.tournaments = 0
        self.evaluations = 0
        self.best: Individual | None = None
        self._cell_of = {ind.id: i for i, ind in enumerate(self.grid.cells)}
        self._pending: deque[int] = deque(ind.id for ind in self.grid.cells)
        self._in_flight: set[int] = set()
        self._unmade: list[Any] = []  # the mutator's draws whose children are not made yet
        self._deferring = 0

    # ---- asking ----------------------------------------------------------------------------

    @property
    def pending(self) -> int:
        """Individuals waiting to be handed out."""
        return len(self._pending)

    @property
    def in_flight(self) -> int:
        """Individuals handed out and not yet told."""
        return len(self._in_flight)

    def ask(self) -> Individual | None:
        """Returns the next individual to evaluate, or None when all are out or done."""
        if not self._pending:
            return None
        self.make_offspring()
        ind_id = self._pending.popleft()
        self._in_flight.add(ind_id)
        return self.individual(ind_id)

    def requeue(self, ind_id: int) -> None:
        """Puts a handed-out individual first in line again (its evaluation was lost).

        Raises:
            KeyError: the individual is not out for evaluation.
        """
        if ind_id not in self._in_flight:
            raise KeyError(f"individual {ind_id} is not out for evaluation")
        self._in_flight.discard(ind_id)
        self._pending.appendleft(ind_id)

    def individual(self, ind_id: int) -> Individual:
        """The living individual with this id.

        Raises:
            KeyError: no such individual in the population (never existed, or replaced).
        """
        cell = self._cell_of.get(ind_id)
        if cell is None:
            raise KeyError(f"individual {ind_id} is not in the population")
        return self.grid.cells[cell]

    def is_alive(self, ind_id: int) -> bool:
        return ind_id in self._cell_of

    # ---- telling ---------------------------------------------------------------------------

    @contextmanager
    def deferring(self) -> Iterator[None]:
        """Tells inside hold their tournaments as always (the RNG draws included), but the
        offspring's genome values are computed when the block ends, all in one pass of the
        mutator (the children of a report's results: see `Mutator`); until then they are NaN.
        An offspring is never a parent before it is evaluated, so no tournament inside needs
        them; `ask` and `state_dict` make them first."""
        self._deferring += 1
        try:
            yield
        finally:
            self._deferring -= 1
            if not self._deferring:
                self.make_offspring()

    def make_offspring(self) -> None:
        """Computes the genome values of offspring whose making was deferred."""
        if self._unmade:
            unmade, self._unmade = self._unmade, []
            self.mutator.make(unmade)

    def tell(self, ind_id: int, fitness: float, details: dict[str, Any] | None = None) -> TellOutcome:
        """Records an evaluation and holds every tournament that became possible.

        Raises:
            KeyError: the individual is not in the population.
            ValueError: it already has a fitness, or the fitness is not a finite number.
        """
        if not isinstance(fitness, (int, float)) or not math.isfinite(fitness):
            raise ValueError(f"fitness of individual {ind_id} must be a finite number, got {fitness!r}")
        ind = self._take(ind_id)
        ind.fitness = float(fitness)
        ind.details = dict(details or {})
        outcome = TellOutcome()
        if self.best is None or ind.fitness > self.best.rank_value:
            self.best = ind
            outcome.new_best = True
        return self._after_evaluation(ind_id, outcome)

    def tell_failed(self, ind_id: int, reason: str) -> TellOutcome:
        """Marks an individual whose evaluation failed for good: it ranks below any fitness."""
        ind = self._take(ind_id)
        ind.failed = True
        ind.details = {"failed": reason}
        return self._after_evaluation(ind_id, TellOutcome())

    def _take(self, ind_id: int) -> Individual:
        ind = self.individual(ind_id)
        if ind.evaluated:
            raise ValueError(f"individual {ind_id} is already evaluated")
        # A result may arrive for an individual that was requeued meanwhile: accept it once.
        self._in_flight.discard(ind_id)
        if ind_id in self._pending:
            self._pending.remove(ind_id)
        return ind

    def _after_evaluation(self, ind_id: int, outcome: TellOutcome) -> TellOutcome:
        self.evaluations += 1
        grid = self.grid
        ready = sorted([a for a in grid.windows_of(self._cell_of[ind_id]) if grid.window_ready(a)])
        while ready:
            # integers(1) draws nothing (numpy returns the low end): skipping it keeps the stream
            anchor = ready.pop(int(self.rng.integers(len(ready))) if len(ready) > 1 else 0)
            record = self._tournament(anchor)
            outcome.tournaments.append(record)
            replaced = {o.cell for o in record.offspring}
            ready = [a for a in ready if not replaced.intersection(grid.window(a))]
            if self.tournaments % len(grid) == 0:
                outcome.progress.append(self.progress())
        if not self._deferring:
            self.make_offspring()
        return outcome

    def _tournament(self, anchor: int) -> TournamentRecord:
        grid = self.grid
        cells = grid.window(anchor)
        ties = self.rng.random(len(cells))  # drawn every time, so the RNG stream never depends on ties
        order = sorted(range(len(cells)), key=lambda k: (grid.cells[cells[k]].rank_value, ties[k]), reverse=True)
        winners = [grid.cells[cells[k]] for k in order[:2]]
        loser_cells = [cells[k] for k in order[2:]]
        losers = [grid.cells[c] for c in loser_cells]
        self.tournaments += 1
        offspring = []
        genomes, drawn = self.mutator.draw([w.genome for w in winners], self.rng)  # as two calls would, in one
        self._unmade += drawn
        for parent, cell, genome in zip(winners, loser_cells, genomes):
            child = Individual(self.next_id, genome, (parent.id,), self.tournaments)
            self.next_id += 1
            offspring.append(Offspring(child.id, cell, parent.id, child.genome))
            del self._cell_of[grid.cells[cell].id]
            grid.cells[cell] = child
            self._cell_of[child.id] = cell
            self._pending.append(child.id)
        return TournamentRecord(
            number=self.tournaments,
            anchor=anchor,
            winners=(winners[0].id, winners[1].id),
            losers=(losers[0].id, losers[1].id),
            offspring=(offspring[0], offspring[1]),
        )

    # ---- reporting -------------------------------------------------------------------------

    def progress(self) -> ProgressRow:
        values = [c.fitness for c in self.grid.cells if c.fitness is not None]
        return ProgressRow(
            tournaments=self.tournaments,
            evaluations=self.evaluations,
            max_fitness=max(values) if values else None,
            mean_fitness=float(np.mean(values)) if values else None,
        )

    def fitness_grid(self) -> list[list[float | None]]:
        """Rows of fitness (None where not evaluated or failed)."""
        cols = self.grid.cols
        cells = self.grid.cells
        return [[c.fitness for c in cells[r * cols : (r + 1) * cols]] for r in range(self.grid.rows)]

    def cell_states(self) -> list[str]:
        """Each cell's state, row-major: "pending", "out" (handed out), "done" or "failed"."""
        pending, out = set(self._pending), self._in_flight
        return ["failed" if c.failed else "done" if c.fitness is not None else
                "out" if c.id in out else "pending" if c.id in pending else "done" for c in self.grid.cells]

    # ---- state (checkpoints) -----------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """The whole population and RNG as plain JSON-able data, a snapshot that shares nothing
        with the live population; individuals out for evaluation count as pending (their leases
        die with the server that gave them)."""
        self.make_offspring()
        return {
            "rows": self.grid.rows,
            "cols": self.grid.cols,
            "next_id": self.next_id,
            "tournaments": self.tournaments,
            "evaluations": self.evaluations,
            "rng": self.rng.bit_generator.state,
            "cells": [_individual_state(c) for c in self.grid.cells],
            "pending": sorted(self._in_flight) + list(self._pending),
            "best": None if self.best is None else _individual_state(self.best),
        }

    @classmethod
    def from_state(cls, template: GenomeTemplate, mutator: Mutator, state: dict[str, Any]) -> GridTournament:
        """Rebuilds a strategy from `state_dict` output (with the same layout and mutator)."""
        self = cls.__new__(cls)
        self.template, self.mutator = template, mutator
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = state["rng"]
        cells = [_individual_from(template, c) for c in state["cells"]]
        self.grid = Grid(state["rows"], state["cols"], cells)
        self.next_id = state["next_id"]
        self.tournaments = state["tournaments"]
        self.evaluations = state["evaluations"]
        self.best = None if state["best"] is None else _individual_from(template, state["best"])
        self._cell_of = {ind.id: i for i, ind in enumerate(cells)}
        self._pending = deque(state["pending"])
        self._in_flight = set()
        self._unmade, self._deferring = [], 0
        return self

    def requeue_all(self) -> None:
        """Every individual out for evaluation goes back to the front of the line."""
        for ind_id in sorted(self._in_flight, reverse=True):
            self._pending.appendleft(ind_id)
        self._in_flight.clear()


def _individual_state(ind: Individual) -> dict[str, Any]:
    return {"id": ind.id, "values": values_text(ind.genome.values), "parents": list(ind.parents),
            "born": ind.born, "fitness": ind.fitness, "failed": ind.failed, "details": dict(ind.details)}


def _individual_from(template: GenomeTemplate, s: dict[str, Any]) -> Individual:
    # values: text (checkpoint version 2) or a list of floats (version 1)
    return Individual(s["id"], template.make(unpack_values(s["values"])), tuple(s["parents"]),
                      s["born"], s["fitness"], s["failed"], dict(s["details"]))

"""Provides what every selection strategy shares: the interface the farm speaks to, and a
population of cells with the bookkeeping of handing individuals out.

A strategy is pure ask/tell (no clock, no thread, no network): `ask` hands out the next
individual to evaluate, `tell` takes its fitness and returns what it did as *steps* (the
grid's tournaments, random search's draws), each a journal record that a replay must make
again the same. The scheduler, the service, recovery, the run reader and the dashboard use
only `Strategy`; a new strategy is a module here and a line in `STRATEGIES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, Sequence

import numpy as np

from evofarm.common.genome import Genome, GenomeTemplate, pack_values, unpack_values

from ..population import Individual, individual_from_record, individual_record
from .breeder import Breeder
from .line import Line


class Mutator(Protocol):
    """Makes offspring genomes: ``draw(parents, rng)`` takes from ``rng`` what calls one per
    parent would, and returns the children and a list of what it drew; ``make(drawn)``
    computes the children's values of what one or more draws drew (see `Breeder.deferring`)."""

    def draw(self, parents: Sequence[Genome], rng: np.random.Generator) -> tuple[list[Genome], list[Any]]: ...

    def make(self, drawn: Sequence[Any]) -> None: ...


@dataclass(frozen=True)
class Offspring:
    id: int
    cell: int
    parent: int | None  # None: drawn at random, no parent
    genome: Genome


@dataclass(frozen=True)
class ProgressRow:
    """One point of the progress curve (Figure 5.3), recorded every population-size steps."""

    steps: int
    evaluations: int
    max_fitness: float | None
    mean_fitness: float | None


@dataclass(frozen=True)
class Step:
    """What one step did (a tournament, a draw): its journal record's kind, its number, the
    cells it touched and the individuals it made; ``fields`` are the rest of the record."""

    kind: str
    number: int
    cells: tuple[int, ...]
    offspring: tuple[Offspring, ...]
    fields: tuple[tuple[str, Any], ...] = ()

    def field(self, name: str) -> Any:
        """One of the strategy's own fields (a tournament's "anchor", "winners", "losers")."""
        return dict(self.fields)[name]

    def record(self) -> dict[str, Any]:
        """The journal record: enough to check that a replay does the same."""
        return {"k": self.kind, "n": self.number, **dict(self.fields), "offspring": [
            [o.id, o.cell, -1 if o.parent is None else o.parent, pack_values(o.genome.values)] for o in self.offspring]}

    def matches(self, rec: dict[str, Any]) -> bool:
        """Whether a journal record says this step (genomes compared as values, so lists of
        floats of older journals match too)."""
        mine = self.record()
        theirs = rec.get("offspring", [])
        return (all(rec.get(k) == v for k, v in mine.items() if k != "offspring") and len(theirs) == len(mine["offspring"])
                and all(a[:3] == b[:3] for a, b in zip(mine["offspring"], theirs))
                and all(np.array_equal(o.genome.values, unpack_values(r[3])) for o, r in zip(self.offspring, theirs)))


@dataclass
class TellOutcome:
    steps: list[Step] = field(default_factory=list)
    progress: list[ProgressRow] = field(default_factory=list)
    new_best: bool = False


class Strategy(Protocol):
    """What the farm needs of a selection strategy (see `CellPopulation` for the usual parts)."""

    unit: ClassVar[str]  # what `steps` counts, in the status and the progress line ("tournaments")
    step_kind: ClassVar[str]  # the journal records its steps make ("tournament")
    steps: int
    evaluations: int
    next_id: int
    best: Individual | None
    rows: int  # the shape the dashboard shows `cells` in
    cols: int
    layout: ClassVar[str]  # "grid": the cells in rows x cols; "list": a population list (no neighbourhood)
    line: Line  # who waits to be handed out, who is out
    breeder: Breeder  # the mutator; ``breeder.deferring()`` puts off making children's genomes

    def ask(self) -> Individual | None: ...

    def requeue(self, ind_id: int) -> None: ...

    def requeue_all(self) -> None: ...

    def tell(self, ind_id: int, fitness: float, details: dict[str, Any] | None = None) -> TellOutcome: ...

    def tell_failed(self, ind_id: int, reason: str) -> TellOutcome: ...

    def individual(self, ind_id: int) -> Individual: ...

    def cells(self) -> list[Individual]: ...

    def view_fields(self, ind: Individual) -> dict[str, Any]: ...

    def state_dict(self) -> dict[str, Any]: ...


class CellPopulation:
    """Individuals in ``rows x cols`` cells, handed out one at a time: its `line` (first the
    initial population, then offspring as steps make them; a lost evaluation goes first again),
    its `breeder` (the mutator), the best so far, the checkpoint state. Subclasses say what a
    result does (`after_evaluation`) and add their own state (`extra_state`)."""

    unit: ClassVar[str] = "steps"
    step_kind: ClassVar[str] = "step"
    layout: ClassVar[str] = "grid"
    # [evolution] settings the constructor takes as keywords: the strategy's own (its entry in
    # `common.settings.STRATEGY_SETTINGS`) or those every strategy has (init, spread)
    options: ClassVar[tuple[str, ...]] = ()

    def __init__(self, template: GenomeTemplate, mutator: Mutator, rows: int, cols: int, rng: np.random.Generator,
                 init: str = "random", spread: float = 0.1, seeded: int | None = None,
                 first: Sequence[Genome] | None = None):
        """``init``: the first population uniform in the ranges ("random"), every one at the
        controller's start genome ("start"), drawn around it ("around", a Gaussian of ``spread``
        times each range), or given (``first``, "run": another run's last population, cell by
        cell); the first ``seeded`` individuals (default: all) so."""
        self.template, self.rng = template, rng
        self.breeder = Breeder(mutator)
        self.rows, self.cols = rows, cols
        self._cells = [Individual(i, template.random(rng)) for i in range(rows * cols)]
        if init == "run":
            given = list(first or ())
            if len(given) != len(self._cells[:seeded]):
                raise ValueError(f"evolution.init = 'run' needs {len(self._cells[:seeded])} genomes, got {len(given)}")
            for ind, genome in zip(self._cells, given):
                ind.genome = genome
        elif init != "random":
            if template.start is None:
                raise ValueError(f"evolution.init = {init!r} needs a controller with a start genome")
            for ind in self._cells[:seeded]:
                ind.genome = template.make(template.start) if init == "start" else template.around(rng, spread)
        self.next_id = rows * cols
        self.steps = 0
        self.evaluations = 0
        self.best: Individual | None = None
        self._cell_of = {ind.id: i for i, ind in enumerate(self._cells)}
        self.line = Line(ind.id for ind in self._cells)

    # ---- asking ----------------------------------------------------------------------------

    def ask(self) -> Individual | None:
        """Returns the next individual to evaluate, or None when all are out or done."""
        if not self.line.waiting:
            return None
        self.breeder.make()
        return self.individual(self.line.hand_out())

    def requeue(self, ind_id: int) -> None:
        """Puts a handed-out individual back in line before every younger one (its evaluation was
        lost, or handed back): see `Line.hand_back`.

        Raises:
            KeyError: the individual is not out for evaluation.
        """
        self.line.hand_back(ind_id)

    def requeue_all(self) -> None:
        """Every individual out for evaluation goes back to the front of the line."""
        self.line.hand_back_all()

    def individual(self, ind_id: int) -> Individual:
        """The living individual with this id.

        Raises:
            KeyError: no such individual in the population (never existed, or replaced).
        """
        cell = self._cell_of.get(ind_id)
        if cell is None:
            raise KeyError(f"individual {ind_id} is not in the population")
        return self._cells[cell]

    def cells(self) -> list[Individual]:
        """The population, row-major."""
        return self._cells

    # ---- telling ---------------------------------------------------------------------------

    def tell(self, ind_id: int, fitness: float, details: dict[str, Any] | None = None) -> TellOutcome:
        """Records an evaluation and makes the steps it allows.

        Raises:
            KeyError: the individual is not in the population.
            ValueError: it already has a fitness, or the fitness is not a finite number.
        """
        if not isinstance(fitness, (int, float)) or not math.isfinite(fitness):
            raise ValueError(f"fitness of individual {ind_id} must be a finite number, got {fitness!r}")
        return self._told(ind_id, float(fitness), dict(details or {}))

    def tell_failed(self, ind_id: int, reason: str) -> TellOutcome:
        """Marks an individual whose evaluation failed for good: it ranks below any fitness."""
        return self._told(ind_id, None, {"failed": reason})

    def _told(self, ind_id: int, fitness: float | None, details: dict[str, Any]) -> TellOutcome:
        ind = self.individual(ind_id)
        if ind.evaluated:
            raise ValueError(f"individual {ind_id} is already evaluated")
        self.line.leave(ind_id)
        outcome = TellOutcome()
        if fitness is None:
            ind.failed = True
        else:
            ind.fitness = fitness
            if self.best is None or fitness > self.best.rank_value:
                self.best = ind
                outcome.new_best = True
        ind.details = details
        self.evaluations += 1
        self.after_evaluation(ind, outcome)
        self.breeder.settle()
        return outcome

    def after_evaluation(self, ind: Individual, outcome: TellOutcome) -> None:
        """What the result of ``ind`` makes happen: steps appended to ``outcome`` (count
        `steps` up, make children with `offspring_of`, put them in cells with `place`, append
        a `Step` of them, then `progress_point`)."""
        raise NotImplementedError

    def cell_of(self, ind_id: int) -> int:
        """The cell a living individual is in."""
        return self._cell_of[ind_id]

    def offspring_of(self, parents: Sequence[Individual]) -> list[Individual]:
        """One child of each parent by the strategy's mutator, in order, with the next ids, born
        at the current step (`steps`, counted up first). Their genomes are made at once, or
        with the other children of a report's results (`Breeder.deferring`): until then NaN."""
        genomes = self.breeder.draw([p.genome for p in parents], self.rng)
        children = []
        for parent, genome in zip(parents, genomes):
            children.append(Individual(self.next_id, genome, (parent.id,), self.steps))
            self.next_id += 1
        return children

    def place(self, cell: int, child: Individual) -> Offspring:
        """Puts a new individual in a cell (its occupant leaves the population) and in line;
        what its step's journal record says of it."""
        del self._cell_of[self._cells[cell].id]
        self._cells[cell] = child
        self._cell_of[child.id] = cell
        self.line.join((child.id,))
        return Offspring(child.id, cell, child.parents[0] if child.parents else None, child.genome)

    def progress_point(self, outcome: TellOutcome) -> None:
        """After a step: every population-size steps, a point of the progress curve."""
        if self.steps % len(self._cells) == 0:
            outcome.progress.append(self.progress())

    # ---- reporting -------------------------------------------------------------------------

    def progress(self) -> ProgressRow:
        values = [c.fitness for c in self._cells if c.fitness is not None]
        return ProgressRow(self.steps, self.evaluations, max(values) if values else None,
                           float(np.mean(values)) if values else None)

    def view_fields(self, ind: Individual) -> dict[str, Any]:
        """The strategy's own columns of an individual in the dashboard's list (age and Pareto
        rank, an objective): none here; the details show fitness, parents and age anyway."""
        return {}

    # ---- state (checkpoints) -----------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """The whole population and RNG as plain JSON-able data, a snapshot that shares nothing
        with the live population; individuals out for evaluation count as pending (their leases
        die with the server that gave them)."""
        self.breeder.make()
        return {
            "rows": self.rows,
            "cols": self.cols,
            "next_id": self.next_id,
            "steps": self.steps,
            "evaluations": self.evaluations,
            "rng": self.rng.bit_generator.state,
            "cells": [individual_record(c, compact=True) for c in self._cells],
            "pending": self.line.state(),
            "best": None if self.best is None else individual_record(self.best, compact=True),
            **self.extra_state(),
        }

    def extra_state(self) -> dict[str, Any]:
        return {}

    @classmethod
    def from_state(cls, template: GenomeTemplate, mutator: Mutator, state: dict[str, Any]):
        """Rebuilds a strategy from `state_dict` output (with the same layout and mutator)."""
        self = cls.__new__(cls)
        self.template, self.breeder = template, Breeder(mutator)
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = state["rng"]
        self.rows, self.cols = state["rows"], state["cols"]
        self._cells = [individual_from_record(template, c) for c in state["cells"]]
        self.next_id = state["next_id"]
        self.steps = state["steps"] if "steps" in state else state[cls.unit]  # named by the unit before
        self.evaluations = state["evaluations"]
        self.best = None if state["best"] is None else individual_from_record(template, state["best"])
        self._cell_of = {ind.id: i for i, ind in enumerate(self._cells)}
        self.line = Line(state["pending"])
        self.restore_extra(state)
        return self

    def restore_extra(self, state: dict[str, Any]) -> None:
        pass

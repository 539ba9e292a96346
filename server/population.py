"""Provides the population grid: individuals on a toroidal grid (seed 002, section 3.2.1).

A grid of ``rows x cols`` cells (7 x 8 by default) each holds one individual. A tournament
window is a 2x2 block anchored at a cell; windows wrap around the edges, so every cell lies in
four windows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from evofarm.common.genome import Genome, GenomeTemplate, unpack_values, values_text


@dataclass
class Individual:
    """One cell's occupant.

    Attributes:
        id: unique within a run, counting from 0.
        genome: what it is.
        parents: ids of the individual(s) it was mutated from (empty for the initial ones).
        born: the tournament it was born in (0 for the initial population).
        fitness: None until evaluated (and for a failed individual).
        failed: evaluation failed too often; ranks below every fitness.
        details: the evaluation's components (alpha, beta, ..., termination reason).
    """

    id: int
    genome: Genome
    parents: tuple[int, ...] = ()
    born: int = 0
    fitness: float | None = None
    failed: bool = False
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def evaluated(self) -> bool:
        return self.fitness is not None or self.failed

    @property
    def rank_value(self) -> float:
        """What tournaments compare: a failed individual is lower than any fitness."""
        return float("-inf") if self.failed or self.fitness is None else self.fitness



def individual_record(ind: Individual, steps: int | None = None, evaluations: int | None = None,
                      compact: bool = False) -> dict[str, Any]:
    """An individual as plain JSON-able data: what best.json, bests.jsonl, exports and
    checkpoints hold. ``compact``: the genome's values as `values_text` (checkpoints) instead of
    a list of floats; ``steps``/``evaluations``: when it was the best (``at_tournament``,
    ``at_evaluation``)."""
    genome = ind.genome.to_plain() if not compact else {"layout": ind.genome.layout, "values": values_text(ind.genome.values)}
    out: dict[str, Any] = {"id": ind.id, "fitness": ind.fitness, "failed": ind.failed, "parents": list(ind.parents),
                           "born": ind.born, "details": dict(ind.details), "genome": genome}
    if steps is not None:
        out["at_tournament"] = steps
    if evaluations is not None:
        out["at_evaluation"] = evaluations
    return out


def individual_from_record(template: GenomeTemplate, rec: dict[str, Any]) -> Individual:
    """The individual of an `individual_record` (or of a checkpoint of version 1 or 2, whose
    cells hold their values at the top, as text or a list of floats)."""
    values = rec["genome"]["values"] if "genome" in rec else rec["values"]
    return Individual(rec["id"], template.make(unpack_values(values)), tuple(rec["parents"]), rec["born"],
                      rec["fitness"], rec["failed"], dict(rec["details"]))

class Grid:
    """Cells in row-major order with toroidal 2x2 windows."""

    def __init__(self, rows: int, cols: int, cells: list[Individual]):
        if rows < 2 or cols < 2:
            raise ValueError(f"a grid tournament needs evolution.rows and cols of 2 or more for its 2x2 "
                             f"windows, got {rows}x{cols}")
        if len(cells) != rows * cols:
            raise ValueError(f"{rows}x{cols} grid needs {rows * cols} cells, got {len(cells)}")
        self.rows, self.cols, self.cells = rows, cols, cells
        # Fixed by the grid's shape; looked up several times per result, so made once.
        self._windows = [self._window(a) for a in range(rows * cols)]
        self._windows_of = [self._anchors(c) for c in range(rows * cols)]

    def __len__(self) -> int:
        return len(self.cells)

    def index(self, row: int, col: int) -> int:
        return (row % self.rows) * self.cols + (col % self.cols)

    def position(self, index: int) -> tuple[int, int]:
        return divmod(index, self.cols)

    def window(self, anchor: int) -> tuple[int, int, int, int]:
        """The four cells of the window whose top-left cell is ``anchor``."""
        return self._windows[anchor]

    def windows_of(self, cell: int) -> tuple[int, ...]:
        """Anchors of the four windows containing ``cell`` (fewer on a 2-wide grid, no repeats)."""
        return self._windows_of[cell]

    def window_ready(self, anchor: int) -> bool:
        cells = self.cells
        for i in self._windows[anchor]:  # a loop, not all() over a generator: this runs four times per result
            if not cells[i].evaluated:
                return False
        return True

    def _window(self, anchor: int) -> tuple[int, int, int, int]:
        r, c = self.position(anchor)
        return (self.index(r, c), self.index(r, c + 1), self.index(r + 1, c), self.index(r + 1, c + 1))

    def _anchors(self, cell: int) -> tuple[int, ...]:
        r, c = self.position(cell)
        anchors = (self.index(r, c), self.index(r - 1, c), self.index(r, c - 1), self.index(r - 1, c - 1))
        return tuple(dict.fromkeys(anchors))

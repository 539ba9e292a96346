"""Provides MAP-Elites (Mouret and Clune 2015): an archive keeps the best individual of each cell
of a grid over behaviour descriptors, and every new individual is a mutated child of an elite
drawn uniformly.

Asynchronous, as the grid tournament: ``rows x cols`` slots hold the candidates of the moment
(the first ones random, as the grid's initial population for the same seed), so that many
workers are busy at once; each result is filed in the archive at once (its descriptors give the
cell, its fitness decides against the cell's elite), and its slot gets the next candidate: the
child of an elite chosen uniformly by the seeded RNG (the experiment's mutation operator), or a
random genome while the archive is empty. Each result is an *insertion* step, journaled with its
outcome, so a replay files every result again the same. The archive is ribs' `GridArchive` over
at most 3 descriptor dimensions, and its `CVTArchive` over more (``cvt_cells`` centroids drawn by
k-means from the seeded RNG and kept in the checkpoints, so a resumed run files as before).

A result is not filed when it failed, its descriptors are not a vector of the archive's
dimensions inside their ranges (they come from the wire), or it ended before ``min_upright_s``
(a minimal criterion: Lehman and Stanley 2010).
"""

from __future__ import annotations

import bisect
import math
from typing import Any, Sequence

import numpy as np

from evofarm.common.descriptors import Dim, describer_for
from evofarm.common.genome import GenomeTemplate

from ..population import Individual, individual_from_record, individual_record
from .base import CellPopulation, Mutator, ProgressRow, Step, TellOutcome

NOT_FILED, IMPROVED, NEW = 0, 1, 2  # ribs' add statuses; NOT_FILED also for a result the archive never sees


GRID_DIMS = 3  # more descriptor dimensions than this: a CVT archive (a grid would be too sparse)
MAP_BINS = 10  # a CVT archive is shown over its first two dimensions in this many bins each


def _archive(template: GenomeTemplate, dims: Sequence[Dim], bins: Sequence[int], centroids: Any = None):
    """ribs' archive: a grid of ``bins``, or with more than `GRID_DIMS` dimensions a CVT archive
    of ``centroids`` (an array, or a seed to draw ``bins[0]`` of them with)."""
    from ribs import archives  # numba compiles on import: only a map-elites run pays it

    ranges, extra = [(d.lo, d.hi) for d in dims], {"ident": ((), np.int64)}
    if len(dims) <= GRID_DIMS:
        return archives.GridArchive(solution_dim=len(template), dims=list(bins), ranges=ranges, extra_fields=extra)
    if isinstance(centroids, np.ndarray):
        return archives.CVTArchive(solution_dim=len(template), centroids=centroids, ranges=ranges, extra_fields=extra)
    return archives.CVTArchive(solution_dim=len(template), centroids=int(bins[0]), ranges=ranges, extra_fields=extra,
                               seed=int(centroids), samples=20_000)


class MapElites(CellPopulation):
    """MAP-Elites over a grid archive (see the module).

    Args:
        dims: the descriptors' dimensions (`descriptors.Describer.dims`).
        bins: cells per dimension (one number: the same for every dimension).
        cvt_cells: the CVT archive's cells, with more than `GRID_DIMS` dimensions.
        min_frames: results that ended before this frame are not filed (0: all are).
    """

    unit = "insertions"
    step_kind = "insertion"
    layout = "archive"
    options = ("bins", "cvt_cells")

    def __init__(self, template: GenomeTemplate, mutator: Mutator, rows: int, cols: int, rng: np.random.Generator,
                 dims: Sequence[Dim] = (), bins: Sequence[int] = (10,), cvt_cells: int = 1000, min_frames: int = 0):
        if not dims:
            raise ValueError("map-elites needs behaviour descriptors (evolution.descriptors)")
        if len(dims) <= GRID_DIMS and len(bins) not in (1, len(dims)):
            raise ValueError(f"evolution.bins has {len(bins)} numbers for {len(dims)} descriptor dimensions "
                             f"({', '.join(d.name for d in dims)}): give one, or one a dimension")
        super().__init__(template, mutator, rows, cols, rng)
        self.dims = list(dims)
        if len(dims) > GRID_DIMS:
            self.bins = [int(cvt_cells)]
        else:
            self.bins = [int(b) for b in (bins if len(bins) == len(dims) else list(bins) * len(dims))]
        self.min_frames = int(min_frames)
        # The CVT's k-means draws from a seed of the run's RNG, so the same seed gives the same cells.
        self.archive = _archive(template, self.dims, self.bins, int(rng.integers(2**31)) if self.cvt else None)
        self.elites: dict[int, Individual] = {}  # by id: the archive's occupants
        self._occupant: dict[int, int] = {}  # archive cell -> its elite's id
        self._ids: list[int] = []  # the elites' ids, sorted: a parent is drawn from them by index
        self.unfiled = 0  # results that never reached the archive (failed, bad descriptors, minimal criterion)

    @staticmethod
    def experiment_options(exp: Any) -> dict[str, Any]:
        """The archive's dimensions (the descriptors on the experiment's robot) and the minimal
        criterion in frames."""
        from evofarm import robots

        frames = math.ceil(exp.evolution.settings.min_upright_s / exp.simulation.frame_s - 1e-9)
        return {"dims": describer_for(exp, robots.ROBOTS.lookup(exp.robot.name)).dims, "min_frames": frames}

    # ---- telling ---------------------------------------------------------------------------

    def after_evaluation(self, ind: Individual, outcome: TellOutcome) -> None:
        status, index = self._file(ind)
        cell = self.cell_of(ind.id)
        self.steps += 1
        if self.elites:
            ids = self._ids
            (child,) = self.offspring_of([self.elites[ids[int(self.rng.integers(len(ids)))] if len(ids) > 1 else ids[0]]])
        else:
            child = Individual(self.next_id, self.template.random(self.rng), (), self.steps)
            self.next_id += 1
        outcome.steps.append(Step("insertion", self.steps, (cell,), (self.place(cell, child),), (
            ("individual", ind.id), ("status", status), ("archive_cell", index))))
        self.progress_point(outcome)

    def _file(self, ind: Individual) -> tuple[int, int]:
        """Offers a result to the archive: ribs' status and the archive cell (-1: not filed)."""
        measures = self.check_descriptors(ind.details.get("descriptors")) if ind.fitness is not None else None
        frames = ind.details.get("N", 0)
        if measures is None or not isinstance(frames, (int, float)) or frames < self.min_frames:
            self.unfiled += 1
            return NOT_FILED, -1
        return self._add(ind, measures)

    def _add(self, ind: Individual, measures: list[float]) -> tuple[int, int]:
        point = np.array([measures])
        index = int(self.archive.index_of(point)[0])
        old = self._occupant.get(index)
        if old is not None and not ind.fitness > self.elites[old].fitness:
            return NOT_FILED, index  # ribs keeps a cell's elite unless beaten (its add would say so, slower)
        info = self.archive.add(ind.genome.values[None, :], np.array([ind.fitness]), point, ident=np.array([ind.id]))
        status = int(info["status"][0])
        if status != NOT_FILED:
            if old is not None:
                del self.elites[old]
                del self._ids[bisect.bisect_left(self._ids, old)]
            self._occupant[index] = ind.id
            self.elites[ind.id] = ind
            bisect.insort(self._ids, ind.id)
        return status, index

    def check_descriptors(self, values: Any) -> list[float] | None:
        """A result's descriptors if they are a vector of the archive's dimensions, finite and in
        range (they come from the wire), else None."""
        if not isinstance(values, list) or len(values) != len(self.dims):
            return None
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
            return None
        if not all(d.lo <= v <= d.hi for d, v in zip(self.dims, values)):
            return None
        return [float(v) for v in values]

    # ---- reporting -------------------------------------------------------------------------

    @property
    def cvt(self) -> bool:
        return len(self.dims) > GRID_DIMS

    @property
    def cells_total(self) -> int:
        return int(np.prod(self.bins))

    def coverage(self) -> float:
        """The fraction of the archive's cells that hold an elite."""
        return len(self.elites) / self.cells_total

    def qd_score(self) -> float:
        """The sum of the elites' fitness (ribs' QD-score with an offset of 0)."""
        return float(sum(e.fitness for e in self.elites.values()))

    def progress(self) -> ProgressRow:
        values = [e.fitness for e in self.elites.values()]
        return ProgressRow(self.steps, self.evaluations, max(values) if values else None,
                           float(np.mean(values)) if values else None)

    def elite_cells(self) -> list[tuple[tuple[int, ...], Individual]]:
        """Every elite with its archive cell's coordinates (a grid's: one per dimension; a CVT's:
        its centroid's number), by cell."""
        if not self.elites:
            return []
        data = self.archive.data()
        grid = data["index"][:, None] if self.cvt else self.archive.int_to_grid_index(data["index"])
        return sorted(((tuple(int(i) for i in g), self.elites[int(k)]) for g, k in zip(grid, data["ident"])),
                      key=lambda pair: pair[0])

    def archive_grid(self) -> list[list[float | None]]:
        """The archive over its first two dimensions (rows: the first, columns: the second; one
        column with one dimension), each cell the best fitness over the other dimensions (a CVT
        archive's elites binned by their descriptors, `MAP_BINS` a dimension)."""
        rows, cols = (MAP_BINS, MAP_BINS) if self.cvt else (self.bins[0], self.bins[1] if len(self.bins) > 1 else 1)
        out: list[list[float | None]] = [[None] * cols for _ in range(rows)]
        for coords, elite in self.elite_cells():
            if self.cvt:
                d0, d1 = self.dims[0], self.dims[1]
                v0, v1 = elite.details["descriptors"][:2]
                r = min(rows - 1, int((v0 - d0.lo) / (d0.hi - d0.lo) * rows))
                c = min(cols - 1, int((v1 - d1.lo) / (d1.hi - d1.lo) * cols))
            else:
                r, c = coords[0], coords[1] if len(coords) > 1 else 0
            if out[r][c] is None or elite.fitness > out[r][c]:
                out[r][c] = elite.fitness
        return out

    def archive_view(self) -> dict[str, Any]:
        """The archive as the farm's status shows it (`wire.ARCHIVE`)."""
        return {"grid": self.archive_grid(), "dims": [[d.name, d.lo, d.hi] for d in self.dims[:2]],
                "elites": len(self.elites), "cells": self.cells_total, "coverage": self.coverage(),
                "qd_score": self.qd_score()}

    def view_fields(self, ind: Individual) -> dict[str, Any]:
        d = ind.details.get("descriptors")
        return {"descriptors": d} if isinstance(d, list) else {}

    # ---- state -----------------------------------------------------------------------------

    def extra_state(self) -> dict[str, Any]:
        return {"dims": [[d.name, d.lo, d.hi] for d in self.dims], "bins": self.bins, "min_frames": self.min_frames,
                "unfiled": self.unfiled, "elites": [individual_record(e, compact=True) for _, e in self.elite_cells()],
                **({"centroids": self.archive.centroids.tolist()} if self.cvt else {})}

    def restore_extra(self, state: dict[str, Any]) -> None:
        self.dims = [Dim(str(n), float(lo), float(hi)) for n, lo, hi in state["dims"]]
        self.bins = [int(b) for b in state["bins"]]
        self.min_frames, self.unfiled = int(state["min_frames"]), int(state["unfiled"])
        self.archive = _archive(self.template, self.dims, self.bins,
                                np.array(state["centroids"], dtype=np.float64) if self.cvt else None)
        self.elites, self._occupant, self._ids = {}, {}, []
        for rec in state["elites"]:  # each in a cell of its own: the order they are added in does not matter
            elite = individual_from_record(self.template, rec)
            self._add(elite, [float(v) for v in elite.details["descriptors"]])

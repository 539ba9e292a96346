"""Provides lookups in a run directory: any individual by id, the best, the population."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from evofarm.common.errors import ConfigError
from evofarm.common.genome import unpack_values

from . import records
from .population import Individual, individual_record
from .runner import Rebuilt, fresh_strategy


def _living(strategy, ind_id: int) -> Individual | None:
    try:
        return strategy.individual(ind_id)
    except KeyError:
        return None


def find_individual(run: Rebuilt, ind_id: int) -> dict[str, Any]:
    """The record of an individual, living or not: from the population, the journal's
    steps (offspring genomes) or the seeded initial population.

    Raises:
        ConfigError: no individual with that id in this run.
    """
    strategy = run.strategy
    living = _living(strategy, ind_id)
    if living is not None:
        return individual_record(living)
    told = {r.individual: r for r in map(records.read, run.journal_records)
            if isinstance(r, (records.Result, records.Failed))}.get(ind_id)

    def evaluated(genome, parents: tuple[int, ...], born: int) -> dict[str, Any]:
        return individual_record(Individual(
            ind_id, genome, parents, born, getattr(told, "fitness", None), isinstance(told, records.Failed),
            told.details if isinstance(told, records.Result) else {}))

    template = run.experiment.template()
    for rec in run.journal_records:
        if records.kind(rec) == strategy.step_kind:
            for oid, _cell, parent, values in rec["offspring"]:
                if oid == ind_id:
                    return evaluated(template.make(unpack_values(values)), () if parent < 0 else (parent,), rec["n"])
    first = _living(fresh_strategy(run.experiment, run.first), ind_id)
    if first is not None:
        return evaluated(first.genome, first.parents, first.born)
    raise ConfigError("--id", ind_id, f"an individual of this run (ids 0 to {strategy.next_id - 1})")


def best_individual(run_dir: Path, run: Rebuilt) -> dict[str, Any]:
    path = Path(run_dir) / "best.json"
    if path.is_file():
        return json.loads(path.read_text())
    if run.strategy.best is not None:
        return individual_record(run.strategy.best)
    raise ConfigError("RUN_DIR", str(run_dir), "a run with at least one evaluated individual")


def population(run: Rebuilt) -> dict[str, Any]:
    """{"cells": [...]}: every cell with row, col, id, fitness, parents, genome (SPEC 8)."""
    s = run.strategy
    cells = []
    for index, ind in enumerate(s.cells()):
        row, col = divmod(index, s.cols)
        cells.append({"row": row, "col": col, "id": ind.id, "fitness": ind.fitness, "failed": ind.failed,
                      "parents": list(ind.parents), "born": ind.born, "details": ind.details,
                      "genome": ind.genome.to_plain()})
    return {"rows": s.rows, "cols": s.cols, "tournaments": s.steps, "unit": s.unit, "evaluations": s.evaluations,
            "cells": cells}


def archive_of(run: Rebuilt, option: str = "--cell") -> Any:
    """The run's strategy, if it keeps an archive of elites (map-elites).

    Raises:
        ConfigError: the run's strategy has no archive.
    """
    if getattr(run.strategy, "elites", None) is None:
        raise ConfigError(option, run.experiment.evolution.strategy, "a run of a strategy with an archive (map-elites)")
    return run.strategy


def elite_at(run: Rebuilt, cell: str) -> dict[str, Any]:
    """The record of the elite in an archive cell given as "I,J[,K]" (one index a dimension).

    Raises:
        ConfigError: not a run with an archive, not a cell of it, or an empty cell.
    """
    archive = archive_of(run)
    shape = "x".join(map(str, archive.bins))
    try:
        coords = tuple(int(part) for part in cell.split(","))
    except ValueError:
        coords = ()
    if len(coords) != len(archive.bins) or not all(0 <= c < b for c, b in zip(coords, archive.bins)):
        raise ConfigError("--cell", cell, f"{len(archive.bins)} indices separated by commas, inside the archive's {shape}")
    for at, elite in archive.elite_cells():
        if at == coords:
            return individual_record(elite)
    raise ConfigError("--cell", cell, f"a cell that holds an elite ({len(archive.elites)} of the {shape} do)")


def archive_rows(run: Rebuilt) -> tuple[list[str], list[list[Any]]]:
    """The archive as a table: each elite's cell, id, fitness, descriptors and genome values."""
    archive = archive_of(run, "--archive")
    n = len(run.experiment.template())
    columns = [*(f"index_{k}" for k in range(len(archive.bins))), "id", "fitness",
               *(d.name for d in archive.dims), *(f"solution_{k}" for k in range(n))]
    rows = [[*at, elite.id, elite.fitness, *elite.details["descriptors"], *elite.genome.values.tolist()]
            for at, elite in archive.elite_cells()]
    return columns, rows


def archive_curve(run: Rebuilt) -> list[tuple[int, float, float]]:
    """(evaluations, coverage, QD-score) after each result that changed the archive, from the
    journal's insertion steps."""
    archive = archive_of(run, "plot")
    fitness_of: dict[int, float] = {}
    held: dict[int, float] = {}  # archive cell -> its elite's fitness
    evaluations, qd, out = 0, 0.0, []
    for rec in run.journal_records:
        k = records.kind(rec)
        if k in ("result", "failed"):
            evaluations += 1
            if k == "result":
                r = records.Result.read(rec)
                fitness_of[r.individual] = r.fitness
        elif k == archive.step_kind and rec.get("status"):
            cell, f = rec["archive_cell"], fitness_of[rec["individual"]]
            qd += f - held.get(cell, 0.0)
            held[cell] = f
            out.append((evaluations, len(held) / archive.cells_total, qd))
    return out

"""Provides the stop condition of a run (SPEC 3, "Stop"): any one limit reached ends it."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class StopCondition:
    """Limits on the strategy's steps (``tournaments``: the grid's tournaments, or another
    strategy's own unit), evaluations, wall time and fitness; None means no limit."""

    tournaments: int | None = None
    evaluations: int | None = None
    wall_time_s: float | None = None
    fitness: float | None = None

    def reason(self, steps: int, evaluations: int, best_fitness: float | None, elapsed_s: float,
               unit: str = "tournaments") -> str | None:
        """Why the run must stop now, or None. The caller supplies the clock reading."""
        if self.tournaments is not None and steps >= self.tournaments:
            return f"{steps} {unit} reached"
        if self.evaluations is not None and evaluations >= self.evaluations:
            return f"{evaluations} evaluations reached"
        if self.wall_time_s is not None and elapsed_s >= self.wall_time_s:
            return f"wall time {self.wall_time_s:g} s reached"
        if self.fitness is not None and best_fitness is not None and best_fitness >= self.fitness:
            return f"fitness {best_fitness:.4g} reached {self.fitness:g}"
        return None

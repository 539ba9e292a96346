"""Provides a run's ``stats.csv``: one progress row every population-size steps (steps,
evaluations, max and mean fitness, wall time), appended as the run goes and read back by a
resume, `evofarm plot` and studies."""

from __future__ import annotations

import csv
from pathlib import Path

from .selection import ProgressRow

COLUMNS = ["steps", "evaluations", "max_fitness", "mean_fitness", "wall_time_s"]  # "tournaments" first before


class StatsFile:
    def __init__(self, path: Path):
        self.path = Path(path)

    def create(self) -> None:
        with open(self.path, "w", newline="") as f:
            csv.writer(f).writerow(COLUMNS)

    def append(self, row: ProgressRow, wall_time_s: float) -> None:
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([
                row.steps, row.evaluations,
                "" if row.max_fitness is None else f"{row.max_fitness:.6f}",
                "" if row.mean_fitness is None else f"{row.mean_fitness:.6f}",
                f"{wall_time_s:.3f}",
            ])

    def timed_rows(self) -> list[tuple[ProgressRow, float | None]]:
        """The rows with their wall times (a torn last line, from a crash mid-write, is left
        out; a file of an older evofarm has no wall times)."""
        def num(text: str | None) -> float | None:
            return float(text) if text else None

        rows = []
        try:
            with open(self.path, newline="") as f:
                for r in csv.DictReader(f):
                    r.setdefault("steps", r.get("tournaments"))  # the first column's name before
                    if None in (r.get(k) for k in COLUMNS[:4]):
                        continue  # a line cut short
                    try:
                        rows.append((ProgressRow(int(r["steps"]), int(r["evaluations"]),
                                                 num(r["max_fitness"]), num(r["mean_fitness"])),
                                     num(r.get("wall_time_s"))))
                    except (TypeError, ValueError, KeyError):
                        continue
        except OSError:
            pass
        return rows

    def rows(self) -> list[ProgressRow]:
        return [row for row, _ in self.timed_rows()]

    def last_steps(self) -> int:
        """Steps of the last row (0 if none)."""
        rows = self.rows()
        return rows[-1].steps if rows else 0

    def throughput(self) -> list[tuple[float, float]]:
        """(wall time in s, evaluations per second since the row before) over the rows."""
        timed = [(t, row.evaluations) for row, t in self.timed_rows() if t is not None]
        return [(t1, (e1 - e0) / (t1 - t0)) for (t0, e0), (t1, e1) in zip(timed, timed[1:]) if t1 > t0]

"""Provides the archive map of a quality-diversity run (map-elites): the archive's cells over its
first two descriptor dimensions coloured by their elite's fitness (empty cells blank), its
counts, and its coverage and QD-score over the time the dashboard has watched."""

from __future__ import annotations

from collections import deque
from typing import Any

from rich.style import Style
from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import Label, Sparkline, Static

from ._grid import fitness_colour, fitness_label

CELL = 5  # characters per cell


def archive_text(archive: dict[str, Any]) -> Text:
    """The map: the first dimension upwards (its high end on top), the second to the right."""
    grid, dims = archive["grid"], archive["dims"]
    values = [v for row in grid for v in row if v is not None]
    low, high = (min(values), max(values)) if values else (0.0, 0.0)
    text = Text(no_wrap=True)
    name0, lo0, hi0 = dims[0]
    text.append(f"↑ {name0} {lo0:g} to {hi0:g}\n", style="dim")
    for row in reversed(grid):
        for v in row:
            if v is None:
                text.append(" " * CELL, style=Style(bgcolor="#181818"))
            else:
                text.append(fitness_label(v), style=Style(color="black", bgcolor=fitness_colour(v, low, high)))
        text.append("\n")
    if len(dims) > 1:
        name1, lo1, hi1 = dims[1]
        text.append(f"→ {name1} {lo1:g} to {hi1:g}", style="dim")
    return text


class ArchiveMap(Vertical):
    """The archive (`wire.ARCHIVE` in the status); replaces the population grid."""

    DEFAULT_CSS = """
    ArchiveMap { height: auto; }
    ArchiveMap #archive-map { height: auto; width: auto; }
    ArchiveMap Sparkline { height: 2; }
    ArchiveMap Label { height: 1; width: 1fr; }
    """
    selected = 0  # nothing to select: the details show the first candidate

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.coverage: deque = deque(maxlen=240)
        self.qd_score: deque = deque(maxlen=240)

    def compose(self) -> ComposeResult:
        yield Static(Text("waiting for the archive…", style="dim"), id="archive-map")
        yield Label("", id="archive-counts")
        yield Label("coverage", id="coverage-label")
        yield Sparkline([], id="coverage")
        yield Label("QD-score", id="qd-label")
        yield Sparkline([], id="qd")

    def update_state(self, status: dict[str, Any]) -> None:
        archive = status.get("archive")
        if archive is None:
            return
        self.coverage.append(archive["coverage"])
        self.qd_score.append(archive["qd_score"])
        self.query_one("#archive-map", Static).update(archive_text(archive))
        best = status.get("best") or {}
        best_text = f"{best['fitness']:.4g}" if best.get("fitness") is not None else "-"
        self.query_one("#archive-counts", Label).update(
            f"elites {archive['elites']} of {archive['cells']} cells   best {best_text}", layout=False)
        self.query_one("#coverage-label", Label).update(f"coverage {100 * archive['coverage']:.1f} %", layout=False)
        self.query_one("#coverage", Sparkline).data = list(self.coverage)
        self.query_one("#qd-label", Label).update(f"QD-score {archive['qd_score']:.4g}", layout=False)
        self.query_one("#qd", Sparkline).data = list(self.qd_score)

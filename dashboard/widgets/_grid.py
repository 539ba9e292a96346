"""Provides the population grid (seed 002, Figure 3.1): cells coloured by fitness, pending and
in-evaluation cells marked, the latest tournament window outlined, one cell selected."""

from __future__ import annotations

import math
from typing import Any

from rich.style import Style
from rich.text import Text
from textual.binding import Binding
from textual.message import Message
from textual.reactive import reactive
from textual.widget import Widget

CELL = 7  # characters per cell: "[12.34]"
# A dark-to-bright ramp (low fitness blue, high yellow), readable on dark terminals.
RAMP = ["#30123b", "#4145ab", "#4675ed", "#39a2fc", "#1bcfd4", "#24eca6", "#61fc6c", "#a4fc3b",
        "#d1e834", "#f3c63a", "#fe9b2d"]


def fitness_colour(value: float, low: float, high: float) -> str:
    # Halves: the span of two finite extremes (+-1e308) overflows, its halves do not.
    span = high / 2 - low / 2
    share = (value / 2 - low / 2) / span if span > 0 else 0.5
    if not math.isfinite(share):
        share = 0.5
    k = int(share * (len(RAMP) - 1) + 0.5)
    return RAMP[max(0, min(len(RAMP) - 1, k))]


def cell_label(cell: dict[str, Any]) -> str:
    state = cell["state"]
    if state == "evaluating":
        return " eval"
    if state == "pending":
        return "  ·· "
    if state == "failed":
        return "fail "
    return fitness_label(cell["fitness"])


def fitness_label(f: float) -> str:
    """A fitness in five characters, with as many decimals as fit."""
    for digits in (2, 1, 0):
        text = f"{f:5.{digits}f}"
        if len(text) <= 5:
            return text
    return f"{f:5.0e}"[:5]


class PopulationGrid(Widget, can_focus=True):
    """The grid; arrow keys move the selection."""

    DEFAULT_CSS = """
    PopulationGrid { height: auto; width: auto; }
    """
    BINDINGS = [
        Binding("up", "move(-1, 0)", "up", show=False), Binding("down", "move(1, 0)", "down", show=False),
        Binding("left", "move(0, -1)", "left", show=False), Binding("right", "move(0, 1)", "right", show=False),
    ]

    cells: reactive[list] = reactive(list, always_update=True)  # a redraw; the size follows `shape`
    """Each cell's status entry (id, state, fitness, parents, born, details), row-major."""
    shape: reactive[tuple] = reactive((7, 8), layout=True)
    """(rows, cols)."""
    window: reactive[tuple] = reactive(())
    """Cells of the latest tournament window."""
    selected: reactive[int] = reactive(0)
    """The selected cell."""

    class Selected(Message):
        """The selection moved."""

        def __init__(self, index: int) -> None:
            super().__init__()
            self.index = index

    def update_state(self, status: dict[str, Any]) -> None:
        self.shape = (status["rows"], status["cols"])
        self.window = tuple(status.get("last_window") or ())
        self.cells = status["cells"]

    def action_move(self, dr: int, dc: int) -> None:
        rows, cols = self.shape
        r, c = divmod(self.selected, cols)
        self.selected = ((r + dr) % rows) * cols + (c + dc) % cols

    def watch_selected(self, index: int) -> None:
        self.post_message(self.Selected(index))

    def on_click(self, event) -> None:
        rows, cols = self.shape
        r, c = event.y, event.x // CELL
        if 0 <= r < rows and 0 <= c < cols:
            self.selected = r * cols + c

    def get_content_width(self, container, viewport) -> int:
        return self.shape[1] * CELL

    def get_content_height(self, container, viewport, width) -> int:
        return self.shape[0] + 1

    def render(self) -> Text:
        rows, cols = self.shape
        cells = self.cells
        text = Text(no_wrap=True)
        if len(cells) != rows * cols:
            return Text("waiting for the farm's state…", style="dim")
        values = [c["fitness"] for c in cells if c["fitness"] is not None]
        low, high = (min(values), max(values)) if values else (0.0, 0.0)
        window = set(self.window)
        for r in range(rows):
            for c in range(cols):
                i = r * cols + c
                cell = cells[i]
                if cell["fitness"] is not None:
                    style = Style(color="black", bgcolor=fitness_colour(cell["fitness"], low, high))
                elif cell["state"] == "failed":
                    style = Style(color="white", bgcolor="#5a0000")
                elif cell["state"] == "evaluating":
                    style = Style(color="black", bgcolor="#c0c0c0", bold=True)
                else:
                    style = Style(color="#a0a0a0", bgcolor="#202020")
                if i == self.selected:
                    style += Style(reverse=True, bold=True)
                left, right = ("[", "]") if i in window else (" ", " ")
                text.append(left, style="bold white" if i in window else "")
                text.append(cell_label(cell), style=style)
                text.append(right, style="bold white" if i in window else "")
            text.append("\n")
        text.append("[ ] latest tournament   ·· pending   eval in evaluation", style="dim")
        return text

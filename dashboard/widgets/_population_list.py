"""Provides the population list, for strategies whose population has no grid (SPEC 7): one row
per individual, best first, with its state, fitness, age and the strategy's own columns (an
objective, a Pareto rank); the selected row's individual is the one the details show."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.message import Message
from textual.widgets import DataTable

BASE = ("individual", "state", "fitness", "age")
STATE_STYLE = {"evaluating": "green", "pending": "dim", "failed": "bold red"}


def ranked(cells: list[dict[str, Any]]) -> list[int]:
    """Cell indices, the fittest first, the unevaluated last (in population order)."""
    return sorted(range(len(cells)), key=lambda i: (cells[i]["fitness"] is None, -(cells[i]["fitness"] or 0.0), i))


def shown(value: Any) -> Text:
    """A cell as text, never markup (a strategy's columns come with the farm's state)."""
    return Text("-" if value is None else f"{value:.4g}" if isinstance(value, float) else str(value))


class PopulationList(DataTable):
    """The population as rows keyed by cell index; rebuilt when its columns change."""

    class Selected(Message):
        """The cursor moved to another individual (a cell index of the status)."""

        def __init__(self, index: int) -> None:
            super().__init__()
            self.index = index

    def on_mount(self) -> None:
        self.cursor_type = "row"
        self.zebra_stripes = True
        self._columns: tuple[str, ...] = ()
        self.selected = -1  # none yet: the fittest, once there is a state

    def update_state(self, status: dict[str, Any]) -> None:
        cells = status["cells"]
        extra = tuple(sorted({k for c in cells for k in (c.get("view") or {})} - set(BASE)))  # a view's age replaces ours
        columns = BASE + extra
        keep = self.selected
        self.clear(columns=columns != self._columns)
        if columns != self._columns:
            for name in columns:
                self.add_column(Text(name), key=name)
            self._columns = columns
        steps, order = status["tournaments"], ranked(cells)
        if not 0 <= keep < len(cells):
            keep = order[0] if order else -1
        for i in order:
            c = cells[i]
            view = c.get("view") or {}
            self.add_row(str(c["id"]), Text(c["state"], style=STATE_STYLE.get(c["state"], "")),
                         shown(c["fitness"]), str(view.get("age", steps - c["born"])), *(shown(view.get(k)) for k in extra),
                         key=str(i))
        if keep >= 0:
            self.move_cursor(row=self.get_row_index(str(keep)), animate=False)
        self.selected = keep

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        event.stop()
        if event.row_key.value is not None:
            self.selected = int(event.row_key.value)
            self.post_message(self.Selected(self.selected))

"""Provides the workers table: machine, id, state, task and frame, time since the last pong,
evaluations done and mean evaluation time. Rows are keyed by worker id and only changed cells
are rewritten, and columns have fixed widths, so hundreds of workers update cheaply."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import DataTable

COLUMNS = ("machine", "worker", "state", "task", "frame", "pong s", "evals", "mean s")
# Fixed widths: re-measuring auto-width columns as values change costs O(rows) per cell update.
WIDTHS = (16, 24, 10, 7, 5, 6, 5, 6)  # fits the right-hand panel of a 160-column terminal
STATE_STYLE = {"evaluating": "green", "idle": "yellow", "lost": "bold red", "gone": "dim", "untrusted": "bold magenta"}


def worker_row(w: dict[str, Any], drained: set[str]) -> tuple:
    host = w["host"] + (" (drained)" if w["host"] in drained else "")
    pong = w.get("last_pong_s")
    mean = w.get("mean_eval_s")
    # Names come from clients: shown as text (a string cell would be parsed as markup).
    return (
        Text(host), Text(w["id"]), Text(w["state"], style=STATE_STYLE.get(w["state"], "")),
        "-" if w.get("task_id") is None else str(w["task_id"]), str(w.get("frame") or 0),
        "-" if pong is None else f"{pong:.1f}", str(w["evaluations"]), "-" if mean is None else f"{mean:.2f}",
    )


class WorkersTable(DataTable):
    """One row per worker the server knows."""

    def on_mount(self) -> None:
        self.cursor_type = "row"
        self.zebra_stripes = True
        for name, width in zip(COLUMNS, WIDTHS):
            self.add_column(name, key=name, width=width)
        self._rows: dict[str, tuple] = {}
        self._hosts: dict[str, str] = {}

    def update_state(self, status: dict[str, Any]) -> None:
        drained = set(status.get("drained") or ())
        seen = set()
        for w in status["workers"]:
            key = w["id"]
            seen.add(key)
            row = worker_row(w, drained)
            old = self._rows.get(key)
            if old is None:
                self.add_row(*row, key=key)
            elif old != row:
                for name, before, after in zip(COLUMNS, old, row):
                    if before != after:
                        self.update_cell(key, name, after)
            self._rows[key], self._hosts[key] = row, w["host"]
        for key in [k for k in self._rows if k not in seen]:
            self.remove_row(key)
            del self._rows[key], self._hosts[key]

    def selected_host(self) -> str | None:
        """The machine of the row under the cursor."""
        if not self._rows or self.cursor_row < 0 or self.cursor_row >= self.row_count:
            return None
        key = self.coordinate_to_cell_key((self.cursor_row, 0)).row_key.value
        return self._hosts.get(key)

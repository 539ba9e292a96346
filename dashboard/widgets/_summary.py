"""Provides the summary: connection, counts, evaluations per second and the time to the stop
condition."""

from __future__ import annotations

from pathlib import PurePath
from typing import Any

from rich.text import Text
from textual.reactive import reactive
from textual.widgets import Static


def fmt_duration(seconds: float) -> str:
    seconds = int(seconds)
    if seconds < 90:
        return f"{seconds} s"
    if seconds < 5400:
        return f"{seconds // 60} min"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


def stop_progress(status: dict[str, Any], rate: float) -> str:
    """How far the stop condition is, and roughly how long is left at the current rate."""
    stop = status.get("stop") or {}
    parts = []
    per_tournament = status["evaluations"] / status["tournaments"] if status["tournaments"] else 2.0
    for key, done, unit in (("tournaments", status["tournaments"], status["unit"]),
                            ("evaluations", status["evaluations"], "evaluations")):
        limit = stop.get(key)
        if limit:
            left = max(0, limit - done)
            evals_left = left * (per_tournament if key == "tournaments" else 1)
            eta = f", ~{fmt_duration(evals_left / rate)} left" if rate > 0 and left else ""
            parts.append(f"{done}/{limit} {unit} ({100 * done / limit:.0f} %{eta})")
    if stop.get("wall_time_s"):
        left = max(0.0, stop["wall_time_s"] - status["elapsed_s"])
        parts.append(f"wall time {fmt_duration(left)} left")
    if stop.get("fitness") is not None:
        parts.append(f"until fitness {stop['fitness']:g}")
    return "; ".join(parts) or "no stop condition (runs until stopped)"


class Summary(Static):
    """The counts of the farm, one block of lines."""

    connection: reactive[str] = reactive("connecting")
    """connecting, connected, disconnected, or a message."""

    def __init__(self, **kwargs) -> None:
        super().__init__("", **kwargs)
        self._status: dict[str, Any] | None = None
        self._rate = 0.0

    def watch_connection(self, value: str) -> None:
        self._redraw()

    def update_state(self, status: dict[str, Any], rate: float) -> None:
        self._status, self._rate = status, rate
        self._redraw()

    def _redraw(self) -> None:
        s = self._status
        text = Text()
        conn = self.connection
        style = {"connected": "bold green", "connecting": "yellow"}.get(conn, "bold red")
        text.append(conn if conn in ("connected", "connecting") else conn.upper(), style=style)
        if s is None:
            self.update(text, layout=False)
            return
        text.append(f"  farm {s['farm']}  ({PurePath(s['experiment']).name})\n", style="bold")
        if s.get("journal_error"):
            text.append(f"JOURNAL CANNOT BE WRITTEN: {s['journal_error']} (no work handed out)\n", style="bold red")
        if s.get("finished"):
            text.append(f"finished: {s['finished']}\n", style="bold magenta")
        elif s.get("paused"):
            text.append("dispatch PAUSED (p resumes)\n", style="bold yellow")
        if s.get("drained"):
            text.append(f"drained: {', '.join(s['drained'])}\n", style="yellow")
        untrusted = (s.get("audit") or {}).get("untrusted")
        if untrusted:  # an audit outvoted them: their results are not believed, they get no tasks
            text.append(f"UNTRUSTED (outvoted by an audit): {', '.join(untrusted)}\n", style="bold magenta")
        best = s.get("best") or {}
        workers = s["workers"]
        live = sum(1 for w in workers if w["state"] in ("idle", "evaluating"))
        lost = sum(1 for w in workers if w["state"] == "lost")
        text.append(f"{s['unit']} {s['tournaments']}   evaluations {s['evaluations']}   "
                    f"eval/s {self._rate:.1f}\n")
        fitness = best.get("fitness")
        text.append(f"best {fitness:.4g} (id {best.get('id', '-')})   " if fitness is not None else "best -   ")
        text.append(f"pending {s['pending']}   in flight {s['in_flight']}\n")
        text.append(f"workers {live} live, {lost} lost, {len(workers)} known   "
                    f"elapsed {fmt_duration(s['elapsed_s'])}\n")
        text.append(f"stop: {stop_progress(s, self._rate)}")
        self.update(text, layout=False)  # a fixed height (app.tcss): no layout pass per state

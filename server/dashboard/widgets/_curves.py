"""Provides the fitness curves (seed 002, Figure 5.3): max and mean fitness over tournaments,
and evaluations per second over the dashboard's last minutes."""

from __future__ import annotations

from typing import Any

from textual.app import ComposeResult
from textual.containers import Vertical
from rich.text import Text
from textual.widgets import Label, Sparkline


class FitnessCurves(Vertical):
    """Three labelled sparklines."""

    DEFAULT_CSS = """
    FitnessCurves { height: auto; }
    FitnessCurves Sparkline { height: 3; margin-bottom: 1; }
    FitnessCurves Label { height: 1; width: 1fr; }
    """

    def compose(self) -> ComposeResult:
        yield Label("max fitness", id="max-label")
        yield Sparkline([], id="max")
        yield Label("mean fitness", id="mean-label")
        yield Sparkline([], id="mean")
        yield Label("evaluations/s", id="rate-label")
        yield Sparkline([], id="rate")

    def update_state(self, status: dict[str, Any], rates: list[float]) -> None:
        history = status.get("history") or []
        maxs = [h[2] for h in history if h[2] is not None]
        means = [h[3] for h in history if h[3] is not None]
        last_t = history[-1][0] if history else 0
        self.query_one("#max", Sparkline).data = maxs
        self.query_one("#mean", Sparkline).data = means
        self.query_one("#rate", Sparkline).data = list(rates)
        # Fixed-size labels: new text needs a redraw, not a layout pass.
        self.query_one("#max-label", Label).update(Text(  # the unit comes with the state: text, not markup
            f"max fitness over {last_t} {status['unit']}: {maxs[-1]:.3f}" if maxs else "max fitness: no progress row yet"),
            layout=False)
        self.query_one("#mean-label", Label).update(
            f"mean fitness: {means[-1]:.3f}" if means else "mean fitness", layout=False)
        self.query_one("#rate-label", Label).update(
            f"evaluations/s: {rates[-1]:.1f}" if rates else "evaluations/s", layout=False)

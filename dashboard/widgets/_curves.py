"""Provides the farm's two charts, drawn by plotext with labelled axes: max and mean fitness
against the strategy's steps (seed 002, Figure 5.3), and evaluations per second against the
dashboard's clock over its last minutes."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import Label
from textual_plotext import PlotextPlot


def _draw(plot: PlotextPlot, lines: list[tuple[list[float], list[float], str, str]], xlabel: str) -> None:
    plt = plot.plt
    plt.clear_data()
    for x, y, label, color in lines:
        if x:
            plt.plot(x, y, label=label, color=color, marker="braille")
    plt.xlabel(xlabel)
    plot.refresh()


class FitnessCurves(Vertical):
    """A fitness chart and a throughput chart, each under a label with the latest value."""

    DEFAULT_CSS = """
    FitnessCurves { height: auto; }
    FitnessCurves PlotextPlot { height: 9; }
    FitnessCurves Label { height: 1; width: 1fr; }
    """

    def compose(self) -> ComposeResult:
        yield Label("fitness: no progress row yet", id="fitness-label")
        yield PlotextPlot(id="fitness")
        yield Label("evaluations/s", id="rate-label")
        yield PlotextPlot(id="rate")

    def update_state(self, status: dict[str, Any], rates: list[tuple[float, float]], now: float) -> None:
        """Draws the status' progress rows and the (time, evaluations/s) samples up to now."""
        unit = status["unit"]
        history = [h for h in status.get("history") or [] if h[2] is not None and h[3] is not None]
        steps = [float(h[0]) for h in history]
        _draw(self.query_one("#fitness", PlotextPlot),
              [(steps, [h[2] for h in history], "max", "green"),
               (steps, [h[3] for h in history], "mean", "cyan")], unit)
        _draw(self.query_one("#rate", PlotextPlot),
              [([t - now for t, _ in rates], [r for _, r in rates], "evaluations/s", "orange")],
              "seconds (0 = now)")
        # Fixed-size labels: new text needs a redraw, not a layout pass; the unit comes with the
        # state, so it is shown as text, never as markup.
        self.query_one("#fitness-label", Label).update(Text(
            f"fitness over {history[-1][0]} {unit}: max {history[-1][2]:.3f}, mean {history[-1][3]:.3f}"
            if history else "fitness: no progress row yet"), layout=False)
        self.query_one("#rate-label", Label).update(
            f"evaluations/s: {rates[-1][1]:.1f}" if rates else "evaluations/s", layout=False)

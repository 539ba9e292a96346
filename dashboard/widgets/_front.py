"""Provides the age-fitness plot of a population whose strategy gives ages and Pareto ranks
(AFPO, seed 003): each evaluated individual at (age, fitness), the front (rank 1) marked."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import Static

WIDTH, HEIGHT = 52, 9


def front_text(cells: list[dict[str, Any]], unit: str) -> Text | None:
    points = [((c.get("view") or {})["age"], c["fitness"], (c.get("view") or {}).get("rank"))
              for c in cells if c["fitness"] is not None and "age" in (c.get("view") or {})]
    if not points:
        return None
    ages, fits = [a for a, _, _ in points], [f for _, f, _ in points]
    a_hi, f_lo, f_hi = max(max(ages), 1), min(fits), max(fits)
    span = (f_hi - f_lo) or 1.0
    grid = [[" "] * WIDTH for _ in range(HEIGHT)]
    for age, f, rank in sorted(points, key=lambda p: p[2] == 1):  # the front drawn last, on top
        x = round(age / a_hi * (WIDTH - 1))
        y = HEIGHT - 1 - round((f - f_lo) / span * (HEIGHT - 1))
        grid[y][x] = "●" if rank == 1 else "·"
    out = Text(no_wrap=True)
    for k, row in enumerate(grid):
        out.append(f"{f_hi:7.3g} " if k == 0 else f"{f_lo:7.3g} " if k == HEIGHT - 1 else " " * 8, style="dim")
        for ch in row:
            out.append(ch, style="bold yellow" if ch == "●" else "dim")
        out.append("\n")
    out.append(" " * 8 + f"0{'age (' + unit + ')':^{WIDTH - 2 - len(str(a_hi))}}{a_hi}\n", style="dim")
    out.append("● the Pareto front (rank 1)   · the others", style="dim")
    return out


class FrontPlot(Static):
    """Fitness against age; hidden for strategies without ages."""

    def update_state(self, status: dict[str, Any]) -> None:
        text = front_text(status["cells"], status["unit"])
        self.display = text is not None
        if text is not None:
            self.update(text, layout=False)

"""Provides the selected cell's details: individual, state, fitness and its components,
parents and age (tournaments since its birth)."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.widgets import Static


def describe_cell(index: int, status: dict[str, Any]) -> Text:
    cell = status["cells"][index]
    text = Text()
    if status.get("layout") == "list":
        text.append(f"individual {cell['id']}\n", style="bold")
    else:
        r, c = divmod(index, status["cols"])
        text.append(f"cell ({r}, {c})  individual {cell['id']}\n", style="bold")
    fitness = cell["fitness"]
    text.append(f"state {cell['state']}   fitness {'-' if fitness is None else f'{fitness:.4f}'}\n")
    parents = ", ".join(map(str, cell["parents"])) or "none (initial population)"
    text.append(f"parents {parents}\n")
    unit = status["unit"]
    text.append(f"born after {cell['born']} {unit}, age {status['tournaments'] - cell['born']} {unit}\n")
    for key, value in sorted((cell.get("view") or {}).items()):
        text.append(f"{key} {value:.4g}\n" if isinstance(value, float) else f"{key} {value}\n")
    for key, value in sorted((cell.get("details") or {}).items()):
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        text.append(f"  {key} = {shown}\n", style="dim" if key.startswith("_") else "")
    return text


class CellDetails(Static):
    """Details of the grid's selected cell."""

    def show(self, index: int, status: dict[str, Any] | None) -> None:
        if status is None or not 0 <= index < len(status.get("cells") or ()):
            self.update(Text("select a cell (arrows in the grid)", style="dim"), layout=False)
        else:
            self.update(describe_cell(index, status), layout=False)

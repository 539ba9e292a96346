"""Provides the selection strategies, by the name experiments give them (``evolution.strategy``)."""

from .base import CellPopulation, ProgressRow, Step, Strategy, TellOutcome
from .grid_tournament import GridTournament
from .random_search import RandomSearch

STRATEGIES: dict[str, type] = {"grid-tournament": GridTournament, "random-search": RandomSearch}

__all__ = ["CellPopulation", "GridTournament", "ProgressRow", "RandomSearch", "STRATEGIES", "Step", "Strategy",
           "TellOutcome"]

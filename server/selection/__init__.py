"""Provides the selection strategies, by the name experiments give them (``evolution.strategy``)."""

from .afpo import AgeFitnessPareto
from .base import CellPopulation, ProgressRow, Step, Strategy, TellOutcome
from .grid_tournament import GridTournament
from .random_search import RandomSearch

STRATEGIES: dict[str, type] = {"grid-tournament": GridTournament, "random-search": RandomSearch, "afpo": AgeFitnessPareto}

__all__ = ["AgeFitnessPareto", "CellPopulation", "GridTournament", "ProgressRow", "RandomSearch", "STRATEGIES", "Step", "Strategy",
           "TellOutcome"]

"""Provides the selection strategies, by the name experiments give them (``evolution.strategy``)."""

from .afpo import AgeFitnessPareto
from .base import CellPopulation, ProgressRow, Step, Strategy, TellOutcome
from .es import EvolutionStrategy
from .grid_tournament import GridTournament
from .random_search import RandomSearch

STRATEGIES: dict[str, type] = {"grid-tournament": GridTournament, "random-search": RandomSearch, "afpo": AgeFitnessPareto,
                               "es": EvolutionStrategy}

__all__ = ["AgeFitnessPareto", "CellPopulation", "EvolutionStrategy", "GridTournament", "ProgressRow", "RandomSearch", "STRATEGIES", "Step", "Strategy",
           "TellOutcome"]

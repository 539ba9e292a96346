"""Provides the selection strategies, by the name experiments give them (``evolution.strategy``)."""

from evofarm.common.plugins import Registry

from .afpo import AgeFitnessPareto
from .base import CellPopulation, Offspring, ProgressRow, Step, Strategy, TellOutcome
from .es import EvolutionStrategy
from .grid_tournament import GridTournament
from .map_elites import MapElites
from .random_search import RandomSearch

STRATEGIES: Registry[type] = Registry("evolution.strategy", {"grid-tournament": GridTournament, "random-search": RandomSearch, "afpo": AgeFitnessPareto,
                               "es": EvolutionStrategy, "map-elites": MapElites})

__all__ = ["AgeFitnessPareto", "CellPopulation", "EvolutionStrategy", "GridTournament", "MapElites", "Offspring", "ProgressRow", "RandomSearch", "STRATEGIES", "Step", "Strategy",
           "TellOutcome"]

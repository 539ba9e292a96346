"""Provides the selection strategies, by the name experiments give them."""

from .grid_tournament import GridTournament, ProgressRow, TellOutcome, TournamentRecord

STRATEGIES = {"grid-tournament": GridTournament}

__all__ = ["GridTournament", "ProgressRow", "STRATEGIES", "TellOutcome", "TournamentRecord"]

"""A strategy with a bug (EVOFARM_PLUGINS=tests.plugins.broken_strategy): once 20 results are
in, making the offspring it owes raises, as a plug-in's mistake would, in the server's loop."""

from evofarm.server.selection import STRATEGIES
from evofarm.server.selection.grid_tournament import GridTournament


class BreaksAfter20(GridTournament):
    def make_offspring(self) -> None:
        if self.evaluations > 20:
            raise RuntimeError("toy strategy bug")
        super().make_offspring()


STRATEGIES["toy-breaks"] = BreaksAfter20

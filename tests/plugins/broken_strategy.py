"""A strategy with a bug (EVOFARM_PLUGINS=tests.plugins.broken_strategy): once 20 results are
in, making the offspring it owes raises, as a plug-in's mistake would, in the server's loop."""

from evofarm.server.selection import STRATEGIES
from evofarm.server.selection.breeder import Breeder
from evofarm.server.selection.grid_tournament import GridTournament


class BreaksAfter20(GridTournament):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.breeder = BrokenBreeder(self.breeder.mutator, self)


class BrokenBreeder(Breeder):
    def __init__(self, mutator, population):
        super().__init__(mutator)
        self.population = population

    def make(self) -> None:
        if self.population.evaluations > 20:
            raise RuntimeError("toy strategy bug")
        super().make()


STRATEGIES["toy-breaks"] = BreaksAfter20

"""A toy strategy, plugged in through the registry alone (evofarm_toys.strategy):
each result's cell gets a mutated copy of the best individual so far."""

from evofarm.server.population import Individual
from evofarm.server.selection import STRATEGIES, CellPopulation, Step, TellOutcome


class BestCopies(CellPopulation):
    unit = "copies"
    step_kind = "copy"

    def after_evaluation(self, ind: Individual, outcome: TellOutcome) -> None:
        cell = self.cell_of(ind.id)
        self.steps += 1
        (child,) = self.offspring_of([self.best or ind])
        outcome.steps.append(Step("copy", self.steps, (cell,), (self.place(cell, child),)))
        self.progress_point(outcome)


STRATEGIES["toy-best-copies"] = BestCopies

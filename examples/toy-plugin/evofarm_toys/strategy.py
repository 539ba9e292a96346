"""A toy strategy, plugged in through the registry alone (evofarm_toys.strategy):
each result's cell gets a mutated copy of the best individual so far."""

from evofarm.server.population import Individual
from evofarm.server.selection import STRATEGIES, CellPopulation, Step, TellOutcome
from evofarm.server.selection.base import Offspring


class BestCopies(CellPopulation):
    unit = "copies"
    step_kind = "copy"

    def _after_evaluation(self, ind: Individual, outcome: TellOutcome) -> None:
        parent = self.best or ind
        cell = self._cell_of[ind.id]
        self.steps += 1
        (genome,), drawn = self.mutator.draw([parent.genome], self.rng)
        self._unmade += drawn
        child = Individual(self.next_id, genome, (parent.id,), self.steps)
        self.next_id += 1
        self._place(cell, child)
        outcome.steps.append(Step("copy", self.steps, (cell,), (Offspring(child.id, cell, parent.id, genome),)))
        self._progress_point(outcome)


STRATEGIES["toy-best-copies"] = BestCopies

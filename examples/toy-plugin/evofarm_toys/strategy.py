"""A toy strategy, plugged in through the registry alone (evofarm_toys.strategy): each result's
cell gets a mutated copy of the best individual so far, or of its own (``[evolution] parent``,
the strategy's own setting)."""

from dataclasses import dataclass

from evofarm.common.settings import STRATEGY_SETTINGS, choice, spec
from evofarm.server.population import Individual
from evofarm.server.selection import STRATEGIES, CellPopulation, Step, TellOutcome


@dataclass(frozen=True)
class Settings:
    parent: str = spec("best", choice("best", "own"), "each new individual copies the best so far, or its cell's own")


class BestCopies(CellPopulation):
    unit = "copies"
    step_kind = "copy"
    options = ("parent",)  # the constructor's keywords, from Settings

    def __init__(self, *args, parent: str = "best", **kwargs):
        super().__init__(*args, **kwargs)
        self.parent = parent

    def after_evaluation(self, ind: Individual, outcome: TellOutcome) -> None:
        cell = self.cell_of(ind.id)
        self.steps += 1
        (child,) = self.offspring_of([self.best if self.parent == "best" and self.best else ind])
        outcome.steps.append(Step("copy", self.steps, (cell,), (self.place(cell, child),)))
        self.progress_point(outcome)


STRATEGY_SETTINGS["toy-best-copies"] = Settings  # every process validates [evolution] with it
STRATEGIES["toy-best-copies"] = BestCopies  # the server makes it

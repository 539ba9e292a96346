"""Provides the breeder of a population: the strategy's mutator, with the making of children's
genome values put off, when asked, until a report's results are all told (one pass of the
mutator for all of them: see `Mutator`)."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Iterator, Sequence

import numpy as np

from evofarm.common.genome import Genome


class Breeder:
    def __init__(self, mutator: Any):
        self.mutator = mutator
        self.unmade: list[Any] = []  # the mutator's draws whose children are not made yet
        self.depth = 0  # nested `deferring` blocks

    def draw(self, parents: Sequence[Genome], rng: np.random.Generator) -> list[Genome]:
        """One child genome of each parent, its values made at once or, inside `deferring`,
        when the block ends (until then NaN)."""
        genomes, drawn = self.mutator.draw(list(parents), rng)  # as one call a parent would
        self.unmade += drawn
        return genomes

    @contextmanager
    def deferring(self) -> Iterator[None]:
        """Tells inside make their steps as always (the RNG draws included), but the children's
        genome values are computed when the block ends, all in one pass. A child is never a
        parent before it is evaluated, so no step inside needs them; the population's `ask`
        and `state_dict` make them first."""
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
            if not self.depth:
                self.make()

    def make(self) -> None:
        """Computes the genome values of the children whose making was put off."""
        if self.unmade:
            unmade, self.unmade = self.unmade, []
            self.mutator.make(unmade)

    def settle(self) -> None:
        """After a tell: the children now, unless inside `deferring`."""
        if not self.depth:
            self.make()

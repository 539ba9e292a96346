"""Provides the ConservativeGaussMutator (seed 002, section 3.2.5).

Each mutable locus mutates with probability 0.2. A mutation adds, with probability 0.6, a uniform
number in +-1 % of the locus' range; with 0.2 a uniform number in +-4 %; with 0.2 a Gaussian
number whose sigma is a fraction of the range (10 % by default: the seed leaves it open). A value
that leaves the range is mirrored at the boundary (``2*min - v``, ``2*max - v``) until it is inside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .genome import Genome


@dataclass(frozen=True)
class ConservativeGaussMutator:
    """Mutates genomes with the seed's three cases; all probabilities are settings."""

    rate: float = 0.2
    p_small: float = 0.6
    p_medium: float = 0.2
    small: float = 0.01
    medium: float = 0.04
    sigma: float = 0.10

    def __call__(self, genome: Genome, rng: np.random.Generator) -> Genome:
        """Returns a mutated copy of ``genome``; the parent is not changed."""
        n = len(genome)
        span = genome.hi - genome.lo
        hit = (rng.random(n) < self.rate) & genome.mutable
        case = rng.random(n)
        uniform = rng.uniform(-1.0, 1.0, n)
        gauss = rng.standard_normal(n)
        step = np.where(
            case < self.p_small,
            uniform * self.small,
            np.where(case < self.p_small + self.p_medium, uniform * self.medium, gauss * self.sigma),
        ) * span
        values = np.where(hit, genome.values + step, genome.values)
        return genome.with_values(mirror(values, genome.lo, genome.hi))


def mirror(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Mirrors values at the bounds, repeatedly, until every value lies in [lo, hi]."""
    v = np.array(values, dtype=np.float64)
    v = np.where(hi > lo, v, lo)  # an empty range has one value; mirroring would never end
    while True:
        below, above = v < lo, v > hi
        if not (below.any() or above.any()):
            return v
        v = np.where(below, 2.0 * lo - v, np.where(above, 2.0 * hi - v, v))

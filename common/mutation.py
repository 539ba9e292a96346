"""Provides the ConservativeGaussMutator (seed 002, section 3.2.5).

Each mutable locus mutates with probability 0.2. A mutation adds, with probability 0.6, a uniform
number in +-1 % of the locus' range; with 0.2 a uniform number in +-4 %; with 0.2 a Gaussian
number whose sigma is a fraction of the range (10 % by default: the seed leaves it open). A value
that leaves the range is mirrored at the boundary (``2*min - v``, ``2*max - v``) until it is inside.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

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
        return self.many([genome], rng)[0]

    def many(self, parents: Sequence[Genome], rng: np.random.Generator) -> list[Genome]:
        """Mutated copies of ``parents``, drawn from ``rng`` exactly as one call per parent in
        order would draw them: the same children, bit for bit."""
        children, drawn = self.draw(parents, rng)
        self.make(drawn)
        return children

    def draw(self, parents: Sequence[Genome], rng: np.random.Generator) -> tuple[list[Genome], list[Drawn]]:
        """Takes from ``rng`` what mutating ``parents`` takes, as `many` would; returns the
        children, whose values are NaN until `make` is given what was drawn. The arithmetic
        waits so that several draws share it: at a few hundred loci a numpy call costs more than
        its arithmetic (a report's eight children in one pass cost about half of what four
        passes of two cost)."""
        if not _one_layout(parents):
            return self._one_by_one(parents, rng)  # several layouts (never in a run)
        k, n = len(parents), len(parents[0])
        # Per parent, in this order: n uniforms in [0, 1) for "mutates", n for the case, n for the
        # uniform step (numpy's uniform(-1, 1) is -1 + 2u of the next one: the same numbers), then
        # n standard normals. A run's RNG stream, and its journal's replay, depend on this order.
        u, gauss = np.empty((k, 3 * n)), np.empty((k, n))
        for row in range(k):
            rng.random(out=u[row])
            rng.standard_normal(out=gauss[row])
        made = np.full((k, n), np.nan)  # the children's values: rows of one array, filled by make
        return [p.with_values(row) for p, row in zip(parents, made)], [Drawn(parents, made, u, gauss)]

    def _one_by_one(self, parents: Sequence[Genome], rng: np.random.Generator) -> tuple[list[Genome], list[Drawn]]:
        children, drawn = [], []
        for p in parents:
            c, d = self.draw([p], rng)
            children += c
            drawn += d
        return children, drawn

    def make(self, drawn: Sequence[Drawn]) -> None:
        """Computes, in place, the children's values of what `draw` drew: those of one layout
        in one pass (the same arithmetic row by row, so the same bits as one draw at a time)."""
        if not _one_layout([d.parents[0] for d in drawn]):  # (a draw's parents share one layout)
            for d in drawn:  # several layouts (never in a run): one draw at a time
                self.make([d])
            return
        first = drawn[0].parents[0]
        n, lo, hi = len(first), first.lo, first.hi
        if len(drawn) == 1:
            u, gauss = drawn[0].u, drawn[0].gauss
        else:
            u, gauss = np.concatenate([d.u for d in drawn]), np.concatenate([d.gauss for d in drawn])
        hit, case, uniform = u[:, :n] < self.rate, u[:, n:2 * n], 2.0 * u[:, 2 * n:] - 1.0
        hit &= first.mutable
        step = gauss * self.sigma  # then the uniform cases over it (putmask: cheaper than where)
        np.putmask(step, case < self.p_small + self.p_medium, uniform * self.medium)
        np.putmask(step, case < self.p_small, uniform * self.small)
        step *= hi - lo
        values = np.array([p.values for d in drawn for p in d.parents], dtype=np.float64)
        made = mirror(np.where(hit, values + step, values), lo, hi)
        row = 0
        for d in drawn:
            d.made[:] = made[row:row + len(d.made)]
            row += len(d.made)


@dataclass(frozen=True)
class Drawn:
    """What `ConservativeGaussMutator.draw` drew for parents of one layout, and their children to make."""

    parents: Sequence[Genome]
    made: np.ndarray  # the children's values, a row each (NaN until made)
    u: np.ndarray  # per parent: 3n uniforms (mutates, case, step)
    gauss: np.ndarray  # per parent: n standard normals


def _one_layout(genomes: Sequence[Genome]) -> bool:
    """Whether the genomes share one layout's bounds and flags (the same arrays: a template's)."""
    first = genomes[0]
    return all(g.lo is first.lo and g.hi is first.hi and g.mutable is first.mutable for g in genomes)


def mirror(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Mirrors values (one genome's, or rows of several) at the bounds, repeatedly, until every
    value lies in [lo, hi]; in place (in a copy if they are not contiguous), and returns them.
    A mutation leaves a few loci out of their range (~6 of a tournament's 770): only those are
    folded, one by one in plain floats (the same arithmetic, so the same bits; numpy calls over
    all loci per fold cost more: 11 against 18 µs)."""
    if not values.flags.c_contiguous:  # folded through a flat view of it
        values = values.copy()
    out = values < lo
    out |= values > hi
    flat = np.flatnonzero(out)
    if len(flat):
        cols, line = flat % len(lo), values.reshape(-1)  # a view: rows are genomes of lo's layout
        line[flat] = [_fold(v, a, b) for v, a, b in zip(line[flat].tolist(), lo.take(cols).tolist(), hi.take(cols).tolist())]
    return values


def _fold(v: float, lo: float, hi: float) -> float:
    if not hi > lo:  # an empty range has one value; mirroring would never end
        return lo
    while v < lo or v > hi:
        v = 2.0 * lo - v if v < lo else 2.0 * hi - v
    return v

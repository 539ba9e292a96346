"""ConservativeGaussMutator (seed 002, 3.2.5): statistics with stated tolerances."""

import math

import numpy as np
import pytest

from evofarm.common.genome import GenomeTemplate
from evofarm.common.mutation import ConservativeGaussMutator, mirror

N = 200_000


def _phi(x):
    return 0.5 * (1 + math.erf(x / math.sqrt(2)))


def _within(p, n, observed, sds=5.0):
    """True if the observed frequency is within `sds` binomial standard deviations of p."""
    return abs(observed - p) <= sds * math.sqrt(p * (1 - p) / n)


@pytest.fixture
def centred():
    lo, hi = np.full(N, -5.0), np.full(N, 5.0)
    return GenomeTemplate(lo, hi, np.ones(N, bool), "t").make(np.zeros(N))


def test_each_locus_mutates_with_probability_0_2(centred):
    child = ConservativeGaussMutator()(centred, np.random.default_rng(1))
    changed = np.mean(child.values != centred.values)
    assert _within(0.2, N, changed)


def test_three_cases_have_the_seeds_probabilities(centred):
    child = ConservativeGaussMutator()(centred, np.random.default_rng(2))
    d = np.abs(child.values - centred.values)[child.values != centred.values] / 10.0  # fraction of range
    n = d.size
    # mixture: 0.6 U(+-1%), 0.2 U(+-4%), 0.2 N(0, 10%) -> probabilities of three magnitude bands
    g1, g4 = 2 * _phi(0.01 / 0.1) - 1, 2 * _phi(0.04 / 0.1) - 1
    p_small = 0.6 + 0.2 * 0.25 + 0.2 * g1
    p_mid = 0.2 * 0.75 + 0.2 * (g4 - g1)
    p_big = 0.2 * (1 - g4)
    assert _within(p_small, n, np.mean(d <= 0.01))
    assert _within(p_mid, n, np.mean((d > 0.01) & (d <= 0.04)))
    assert _within(p_big, n, np.mean(d > 0.04))
    # the Gaussian sigma is 10 % of the range: its far tail (> 25 %) has 0.2 * 1.24 % of mutations
    assert _within(0.2 * 2 * (1 - _phi(2.5)), n, np.mean(d > 0.25))


def test_sigma_is_configurable(centred):
    child = ConservativeGaussMutator(p_small=0.0, p_medium=0.0, sigma=0.02)(centred, np.random.default_rng(3))
    d = (child.values - centred.values)[child.values != centred.values] / 10.0
    assert abs(np.std(d) - 0.02) < 0.02 * 0.02


def test_values_stay_in_range_at_the_edges(rng):
    n = 50_000
    lo, hi = np.zeros(n), np.ones(n)
    t = GenomeTemplate(lo, hi, np.ones(n, bool), "t")
    g = t.make(rng.choice([0.0, 1.0, 0.001, 0.999], n))
    mut = ConservativeGaussMutator(sigma=3.0)  # steps of several ranges: mirrored many times
    for _ in range(5):
        g = mut(g, rng)
        assert np.all(g.values >= 0.0) and np.all(g.values <= 1.0)


def test_mirror_reflects_repeatedly_as_the_seed_says():
    lo, hi = np.array([0.0] * 5), np.array([1.0] * 5)
    v = np.array([-0.3, 1.25, 2.5, -1.75, 0.4])
    # -0.3 -> 0.3; 1.25 -> 0.75; 2.5 -> -0.5 -> 0.5; -1.75 -> 1.75 -> 0.25; inside stays
    np.testing.assert_allclose(mirror(v, lo, hi), [0.3, 0.75, 0.5, 0.25, 0.4])


def test_immutable_loci_never_change(rng):
    n = 10_000
    mutable = rng.random(n) < 0.5
    t = GenomeTemplate(np.full(n, -1.0), np.full(n, 1.0), mutable, "t")
    g = t.random(rng)
    child = ConservativeGaussMutator(rate=1.0)(g, rng)
    assert np.array_equal(child.values[~mutable], g.values[~mutable])
    assert np.all(child.values[mutable] != g.values[mutable])


def test_mutation_uses_only_the_given_generator(centred):
    a = ConservativeGaussMutator()(centred, np.random.default_rng(7))
    b = ConservativeGaussMutator()(centred, np.random.default_rng(7))
    assert a == b and a is not centred

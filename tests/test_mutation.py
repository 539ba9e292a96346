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
    np.testing.assert_allclose(mirror(v.copy(), lo, hi), [0.3, 0.75, 0.5, 0.25, 0.4])
    # rows of several genomes, and a view that is not contiguous (folded through a copy)
    np.testing.assert_allclose(mirror(np.array([v, v[::-1]]), lo, hi), [[0.3, 0.75, 0.5, 0.25, 0.4], [0.4, 0.25, 0.5, 0.75, 0.3]])
    np.testing.assert_allclose(mirror(np.repeat(v, 2)[::2], lo, hi), [0.3, 0.75, 0.5, 0.25, 0.4])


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


def _one_locus_at_a_time(genome, rng, m):
    """The seed's rule written out per locus in plain floats, with the draws the mutator is
    bound to (a run's journal replays only if they never change): n uniforms for "mutates", n for
    the case, n uniforms in [-1, 1), n standard normals."""
    n = len(genome)
    mutates, case, uniform, gauss = rng.random(n), rng.random(n), rng.uniform(-1.0, 1.0, n), rng.standard_normal(n)
    out = []
    for i in range(n):
        v, lo, hi = float(genome.values[i]), float(genome.lo[i]), float(genome.hi[i])
        if mutates[i] < m.rate and genome.mutable[i]:
            if case[i] < m.p_small:
                step = uniform[i] * m.small
            elif case[i] < m.p_small + m.p_medium:
                step = uniform[i] * m.medium
            else:
                step = gauss[i] * m.sigma
            v = v + step * (hi - lo)
        if not hi > lo:
            v = lo
        while v < lo or v > hi:
            v = 2.0 * lo - v if v < lo else 2.0 * hi - v
        out.append(v)
    return np.array(out)


def _layouts(rng, count):
    for k in range(count):
        n = int(rng.integers(1, 400))
        lo = rng.uniform(-3.0, 1.0, n)
        hi = lo + rng.choice([0.0, 0.02, 2.0], n, p=[0.05, 0.15, 0.8])  # empty and narrow ranges too
        t = GenomeTemplate(lo, hi, rng.random(n) < 0.9, "t")
        parents = [t.random(rng) for _ in range(int(rng.integers(1, 4)))]
        if k % 4 == 0:  # a parent outside its bounds (a hand-made genome) is mirrored in, hit or not
            parents[0] = t.make(np.where(rng.random(n) < 0.1, rng.uniform(-9.0, 9.0, n), parents[0].values))
        yield parents


@pytest.mark.parametrize("settings", [{}, {"sigma": 3.0, "rate": 1.0}, {"p_small": 0.0, "p_medium": 0.5}])
def test_children_are_bit_for_bit_the_seeds_rule_one_call_or_many(settings):
    m = ConservativeGaussMutator(**settings)
    for parents in _layouts(np.random.default_rng(5), 150):
        seed = int(np.random.default_rng(len(parents[0])).integers(1 << 31))
        ref_rng, one_rng, many_rng = (np.random.default_rng(seed) for _ in range(3))
        expected = [_one_locus_at_a_time(p, ref_rng, m) for p in parents]
        singly = [m(p, one_rng) for p in parents]
        together = m.many(parents, many_rng)
        for want, a, b in zip(expected, singly, together):
            assert want.tobytes() == a.values.tobytes() == b.values.tobytes()
        assert ref_rng.random() == one_rng.random() == many_rng.random()  # the same draws, no more


def test_many_takes_parents_of_different_layouts_one_by_one(rng):
    a = GenomeTemplate(np.zeros(5), np.ones(5), np.ones(5, bool), "a")
    b = GenomeTemplate(np.full(7, -2.0), np.full(7, 2.0), np.ones(7, bool), "b")
    parents = [a.random(rng), b.random(rng), a.random(rng)]
    m = ConservativeGaussMutator(rate=1.0)
    together = m.many(parents, np.random.default_rng(3))
    one_rng = np.random.default_rng(3)
    assert [c.layout for c in together] == ["a", "b", "a"]
    assert all(x == m(p, one_rng) for x, p in zip(together, parents))


def test_draws_made_together_are_the_children_made_one_by_one(rng):
    """What the server does with a report's tournaments: several draws, one `make` (also across
    layouts), the same bits as `many` per draw; until made, the children are NaN."""
    a = GenomeTemplate(np.zeros(5), np.ones(5), np.ones(5, bool), "a")
    b = GenomeTemplate(np.full(7, -2.0), np.full(7, 2.0), np.ones(7, bool), "b")
    m = ConservativeGaussMutator(rate=0.5)
    for layouts in ([a, a, a], [a, b, a]):
        parents = [[t.random(rng), t.random(rng)] for t in layouts]
        one_rng, together_rng = np.random.default_rng(8), np.random.default_rng(8)
        expected = [m.many(ps, one_rng) for ps in parents]
        children, drawn = [], []
        for ps in parents:
            c, d = m.draw(ps, together_rng)
            children.append(c)
            drawn += d
        assert all(np.isnan(c.values).all() for cs in children for c in cs)
        m.make(drawn)
        assert [[c.values.tobytes() for c in cs] for cs in children] == [[c.values.tobytes() for c in cs] for cs in expected]

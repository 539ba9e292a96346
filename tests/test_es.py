"""The (mu/rho + lambda) ES (seed 001): evaluation counts, step sizes that adapt on a sphere,
random marriage, plus and comma selection, the start genome, and a checkpoint that resumes to
the unbroken run's population."""

import json

import numpy as np
import pytest

from evofarm.common.genome import GenomeTemplate
from evofarm.server.selection import EvolutionStrategy

N = 6
T = GenomeTemplate(np.full(N, -5.0), np.full(N, 5.0), np.ones(N, bool), "t", start=np.full(N, 2.0))


def es(seed=1, mu=5, lam=20, **kw):
    return EvolutionStrategy(T, None, 1, mu, np.random.default_rng(seed), offspring=lam, **kw)


def sphere(ind):
    return -float(np.sum((ind.genome.values - 0.3) ** 2))


def run(s, evaluations):
    gens = 0
    for _ in range(evaluations):
        ind = s.ask()
        gens += len(s.tell(ind.id, sphere(ind)).steps)
    return gens


def test_exactly_mu_plus_g_lambda_evaluations_make_g_generations():
    s = es(mu=10, lam=20)
    assert len(s.cells()) == 30 and len(s.line.waiting) == 30
    assert run(s, 30) == 1 and s.steps == 1 and len(s.line.waiting) == 20
    assert run(s, 20 * 12) == 12 and s.steps == 13 and s.evaluations == 10 + 13 * 20


def test_step_sizes_adapt_and_a_sphere_falls_by_orders_of_magnitude():
    """(5/2 + 20), the seed's tau = 1 and initial sigma 1, from the start genome (error 17.3):
    after 605 evaluations the median error of five seeds is two orders of magnitude smaller."""
    errors, sigmas = [], []
    for seed in range(5):
        s = es(seed=seed, init="start")
        start = -sphere(s.cells()[0])
        run(s, 5 + 20 * 30)
        errors.append(-s.best.fitness)
        sigmas.append(np.median([s.view_fields(c)["sigma"] for c in s.cells()[:5]]))
    assert np.median(errors) < start * 1e-2, (start, errors)
    assert np.median(sigmas) < 0.2, "the steps shrink as the parents close in"


def test_offspring_mix_rho_random_parents_and_plus_keeps_the_best_parents():
    s = es(mu=4, lam=6, mix=2)
    children = s.cells()[4:]
    assert all(len(set(c.parents)) == 2 and set(c.parents) <= {0, 1, 2, 3} for c in children)
    before = {c.id: None for c in s.cells()[:4]}
    run(s, 10)
    everyone = sorted(list(before) + [c.id for c in children])
    parents = [c.id for c in s.cells()[:4]]
    assert all(c.fitness is not None for c in s.cells()[:4]), "parents keep their fitness: not evaluated again"
    assert len(s.line.waiting) == 6 and set(parents) <= set(everyone)


def test_comma_selection_takes_the_next_parents_from_the_offspring_alone():
    s = es(mu=3, lam=6, selection="comma")
    first = {c.id for c in s.cells()[:3]}
    run(s, 9)
    assert not first & {c.id for c in s.cells()[:3]}


def test_the_start_genome_seeds_every_parent():
    s = es(init="start")
    assert all(np.array_equal(c.genome.values, T.start) for c in s.cells()[:5])
    with pytest.raises(ValueError, match="start genome"):
        EvolutionStrategy(GenomeTemplate(T.lo, T.hi, T.mutable, "t"), None, 1, 5, np.random.default_rng(0), init="start")


def test_a_checkpoint_mid_generation_resumes_to_the_unbroken_runs_population():
    unbroken = es(seed=9)
    run(unbroken, 25 + 20 * 4)
    half = es(seed=9)
    run(half, 25 + 20 + 7)
    resumed = EvolutionStrategy.from_state(T, None, json.loads(json.dumps(half.state_dict())))
    run(resumed, 13 + 20 * 2)
    assert resumed.steps == unbroken.steps == 5
    assert [c.id for c in resumed.cells()] == [c.id for c in unbroken.cells()]
    assert all(np.array_equal(a.genome.values, b.genome.values) for a, b in zip(resumed.cells(), unbroken.cells()))
    assert all(resumed.view_fields(a) == unbroken.view_fields(b) for a, b in zip(resumed.cells(), unbroken.cells()))

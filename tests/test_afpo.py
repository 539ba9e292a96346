"""AFPO (seed 003): the Pareto fronts, a generation's selection and ages, the bi-objective
variant, and a checkpoint that resumes to the same populations as an unbroken run."""

import json

import numpy as np

from evofarm.common.genome import GenomeTemplate
from evofarm.common.mutation import ConservativeGaussMutator
from evofarm.server.selection import AgeFitnessPareto
from evofarm.server.selection.afpo import pareto_fronts

T = GenomeTemplate(np.full(5, -1.0), np.full(5, 1.0), np.ones(5, bool), "t")


def afpo(seed=1, rows=2, cols=2, **kw):
    return AgeFitnessPareto(T, ConservativeGaussMutator(), rows, cols, np.random.default_rng(seed), **kw)


def score(ind):
    return float(-np.sum((ind.genome.values - 0.3) ** 2))


def evaluate_all(s, fitness=score, details=None):
    """Evaluates one generation: until its selection's step."""
    steps = []
    while not steps and (ind := s.ask()) is not None:
        steps += s.tell(ind.id, fitness(ind), details(ind) if details else None).steps
    return steps


def test_the_fronts_of_a_known_set_of_age_fitness_points():
    # (age, fitness): the front is the youngest of each fitness level that nobody younger beats
    ages_fitness = [(0, 1.0), (1, 3.0), (2, 2.0), (3, 5.0), (0, 0.5), (3, 4.0), (5, 5.0)]
    fronts = pareto_fronts([(-a, f) for a, f in ages_fitness])
    assert fronts == [[0, 1, 3], [2, 4, 5, 6]]
    assert pareto_fronts([(1, 1), (1, 1)]) == [[0, 1]], "equal points do not dominate each other"


def test_a_generation_keeps_n_of_2n_plus_1_makes_n_children_and_a_newcomer_and_ages_them():
    s = afpo()
    assert len(s.cells()) == 9 and len(s.line.waiting) == 9
    steps = evaluate_all(s)
    assert [st.kind for st in steps] == ["generation"] and s.steps == 1
    survivors = steps[0].field("survivors")
    assert len(survivors) == 4 and len(set(survivors)) == 4
    children = s.cells()[4:]
    assert [c.parents[0] for c in children[:4]] == survivors and children[4].parents == ()
    assert len(s.line.waiting) == 5, "a generation evaluates N + 1"
    assert all(s.age(c) == 1 for c in s.cells()[:4]), "the first generation's lineages began at 0"
    assert [s.age(c) for c in children] == [1, 1, 1, 1, 0], "children inherit their parent's age"
    evaluate_all(s)
    view = [s.view_fields(c) for c in s.cells()]
    assert view[0]["rank"] == 1 and all(v["rank"] >= 1 for v in view[:4]), "survivors, best front first"
    assert all("rank" not in v and v["age"] <= 2 for v in view[4:]) and view[-1]["age"] == 0, "the new children"


def test_the_youngest_fittest_survive_and_the_fitness_trims_an_overfull_front():
    s = afpo(rows=1, cols=2)  # N = 2 of 5: with equal ages the front is the fittest alone
    fitness = {0: 1.0, 1: 5.0, 2: 3.0, 3: 4.0, 4: 2.0}
    steps = evaluate_all(s, lambda ind: fitness[ind.id])
    assert steps[0].field("survivors") == [1, 3], "the front (5) first, then the best of the next (4)"


def test_the_bi_objective_variant_selects_on_the_named_components():
    s = afpo(rows=1, cols=2, objectives=("f_r", "f_e"))
    comps = {0: (0.9, 0.1), 1: (0.1, 0.9), 2: (0.5, 0.5), 3: (0.4, 0.4), 4: (0.2, 0.2)}
    steps = evaluate_all(s, lambda ind: 0.0, lambda ind: dict(zip(("f_r", "f_e"), comps[ind.id])))
    # The front is 0, 1 and 2; two fit: equal fitness and age, so the lower ids.
    assert steps[0].field("survivors") == [0, 1]


def test_a_checkpoint_mid_generation_resumes_to_the_same_populations_as_an_unbroken_run():
    def drive(s, results):
        for _ in range(results):
            ind = s.ask()
            s.tell(ind.id, score(ind))

    unbroken = afpo(seed=4, rows=2, cols=3)
    drive(unbroken, 13 + 7 * 5)
    half = afpo(seed=4, rows=2, cols=3)
    drive(half, 13 + 7 * 2 + 3)  # three results into a generation
    state = json.loads(json.dumps(half.state_dict()))
    resumed = AgeFitnessPareto.from_state(T, ConservativeGaussMutator(), state)
    drive(resumed, 7 * 3 - 3)
    assert resumed.steps == unbroken.steps == 6
    assert [c.id for c in resumed.cells()] == [c.id for c in unbroken.cells()]
    assert all(np.array_equal(a.genome.values, b.genome.values) for a, b in zip(resumed.cells(), unbroken.cells()))
    assert [resumed.age(c) for c in resumed.cells()] == [unbroken.age(c) for c in unbroken.cells()]


def test_a_farm_run_killed_mid_generation_resumes_to_an_unbroken_runs_population(tmp_path):
    """A real farm (one worker: results come back in the order they go out): kill -9 of the run
    three results into its third generation, then a resume, ends with the unbroken run's population."""
    from .farm_helpers import killed_and_resumed

    exp = tmp_path / "a.toml"
    exp.write_text('preset = "darwin-e16"\n[evolution]\nstrategy = "afpo"\nrows = 2\ncols = 3\n')
    resumed, unbroken = killed_and_resumed(tmp_path, exp, generations=5, kill_at_results=13 + 7 + 3, total=13 + 4 * 7)
    assert resumed == unbroken

"""The grid population and local 2x2 tournament selection (seed 002, 3.2.4)."""

import numpy as np
import pytest

from evofarm.common.genome import GenomeTemplate
from evofarm.common.mutation import ConservativeGaussMutator
from evofarm.server.population import Grid, Individual
from evofarm.server.selection import GridTournament
from evofarm.server.stop import StopCondition

N_LOCI = 12
TARGET = np.linspace(-0.8, 0.8, N_LOCI)


def analytic_fitness(genome):
    """A cheap fitness with its maximum 0 at TARGET."""
    return -float(np.sum((genome.values - TARGET) ** 2))


def make(seed=0, rows=7, cols=8):
    t = GenomeTemplate(np.full(N_LOCI, -1.0), np.full(N_LOCI, 1.0), np.ones(N_LOCI, bool), "t")
    return GridTournament(t, ConservativeGaussMutator(), rows, cols, np.random.default_rng(seed))


def evaluate_all_pending(s, fitness=analytic_fitness):
    """Evaluates the individuals pending now (their offspring wait for the next call)."""
    batch = [s.ask() for _ in range(len(s.line.waiting))]
    return [s.tell(ind.id, fitness(ind.genome)) for ind in batch]


def test_windows_wrap_around_the_edges():
    g = Grid(7, 8, [None] * 56)
    assert g.window(g.index(6, 7)) == (55, 48, 7, 0)
    assert set(g.windows_of(0)) == {0, g.index(6, 0), g.index(0, 7), g.index(6, 7)}
    for cell in range(56):
        assert all(cell in g.window(a) for a in g.windows_of(cell))
        assert len(g.windows_of(cell)) == 4


def test_initial_population_is_pending_in_cell_order():
    s = make()
    assert len(s.line.waiting) == 56 and len(s.line.out) == 0
    assert [s.ask().id for _ in range(3)] == [0, 1, 2]
    assert len(s.line.out) == 3


def test_tournament_waits_for_a_fully_evaluated_window():
    s = make()
    g = s.grid
    window = g.window(g.index(3, 3))
    for cell in window[:3]:
        assert s.tell(g.cells[cell].id, 1.0).steps == []
    out = s.tell(g.cells[window[3]].id, 2.0)
    assert len(out.steps) == 1 and out.steps[0].field("anchor") == g.index(3, 3)
    assert s.tournaments == 1


def test_tournament_keeps_winners_replaces_losers_and_touches_nothing_else():
    s = make(seed=3)
    g = s.grid
    anchor = g.index(6, 7)  # the window wraps around both edges
    window = g.window(anchor)
    before = list(g.cells)
    fitness = {window[0]: 4.0, window[1]: 1.0, window[2]: 3.0, window[3]: 2.0}
    outs = [s.tell(g.cells[c].id, f) for c, f in fitness.items()]
    rec = outs[-1].steps[0]
    assert set(rec.field("winners")) == {before[window[0]].id, before[window[2]].id}
    assert set(rec.field("losers")) == {before[window[1]].id, before[window[3]].id}
    for cell in range(56):
        if cell not in (window[1], window[3]):
            assert g.cells[cell] is before[cell], f"cell {cell} changed"
    assert g.cells[window[0]].fitness == 4.0 and g.cells[window[2]].fitness == 3.0
    for cell in (window[1], window[3]):
        child = g.cells[cell]
        assert child.fitness is None and child.born == 1
        (parent_id,) = child.parents
        parent = before[window[0]] if parent_id == before[window[0]].id else before[window[2]]
        assert parent_id in rec.field("winners")
        changed = np.mean(child.genome.values != parent.genome.values)
        assert changed < 1.0, "a child is a mutated copy of its parent, not a new random genome"
    # one child per winner
    assert {g.cells[c].parents[0] for c in (window[1], window[3])} == set(rec.field("winners"))
    # the children are pending, last in line
    assert len(s.line.waiting) == 56 - 4 + 2


def test_ties_are_broken_by_the_seeded_rng():
    winners = set()
    for seed in range(30):
        s = make(seed=seed)
        g = s.grid
        outs = [s.tell(g.cells[c].id, 1.0) for c in g.window(0)]
        winners.add(tuple(outs[-1].steps[0].field("winners")))
    assert len(winners) > 1


def test_same_seed_and_results_give_the_same_population():
    a, b = make(seed=11), make(seed=11)
    for s in (a, b):
        for _ in range(4):
            evaluate_all_pending(s)
    assert a.tournaments == b.tournaments > 0
    assert [c.id for c in a.grid.cells] == [c.id for c in b.grid.cells]
    assert all(x.genome == y.genome and x.fitness == y.fitness for x, y in zip(a.grid.cells, b.grid.cells))
    c = make(seed=12)
    evaluate_all_pending(c)
    assert any(x.genome != y.genome for x, y in zip(a.grid.cells, c.grid.cells))


def test_progress_rows_every_grid_size_tournaments():
    s = make(seed=5)
    rows = []
    while s.tournaments < 56 * 3:
        for out in evaluate_all_pending(s):
            rows += out.progress
    assert [r.steps for r in rows][:3] == [56, 112, 168]
    assert all(r.max_fitness >= r.mean_fitness for r in rows)


def test_strategy_improves_an_analytic_fitness():
    s = make(seed=21)
    evaluate_all_pending(s)
    first_best = s.best.fitness
    while s.tournaments < 3000:
        evaluate_all_pending(s)
    assert s.best.fitness > first_best + 0.5 * abs(first_best), (first_best, s.best.fitness)
    assert s.progress().mean_fitness > first_best


def test_tell_refuses_misuse():
    s = make()
    ind = s.ask()
    with pytest.raises(ValueError, match="finite"):
        s.tell(ind.id, float("nan"))
    s.tell(ind.id, 1.0)
    with pytest.raises(ValueError, match="already evaluated"):
        s.tell(ind.id, 1.0)
    with pytest.raises(KeyError, match="not in the population"):
        s.tell(10_000, 1.0)


def test_requeue_puts_the_individual_first_in_line():
    s = make()
    a, b = s.ask(), s.ask()
    s.requeue(b.id)
    assert s.ask().id == b.id
    with pytest.raises(KeyError):
        s.requeue(999)
    assert a.id == 0


def test_tasks_handed_back_together_are_handed_out_again_in_their_order():
    """A stopping worker hands back what it holds, oldest first, in one report: each went to the
    front of the line, so they came out again newest first, and a resumed one-worker study
    (whose worker's hand-back raced its server's stop) ended with another table than an
    unbroken one."""
    s = make()
    held = [s.ask() for _ in range(3)]
    for ind in held:
        s.requeue(ind.id)
    assert [s.ask().id for _ in range(4)] == [ind.id for ind in held] + [3]
    s.requeue(held[1].id)  # one lost alone is first again
    assert s.ask().id == held[1].id


def test_failed_individuals_lose_every_tournament():
    s = make(seed=2)
    g = s.grid
    window = g.window(0)
    failed_id = g.cells[window[0]].id
    s.tell_failed(failed_id, "simulation raised")
    outs = [s.tell(g.cells[c].id, -1e9) for c in window[1:]]
    rec = outs[-1].steps[0]
    assert failed_id in rec.field("losers")


def test_stop_condition_reports_the_first_limit_reached():
    stop = StopCondition(tournaments=10, evaluations=100, wall_time_s=5.0, fitness=3.0)
    assert stop.reason(9, 99, 2.9, 4.9) is None
    assert "tournaments" in stop.reason(10, 0, None, 0)
    assert "evaluations" in stop.reason(0, 100, None, 0)
    assert "wall time" in stop.reason(0, 0, None, 5.0)
    assert "fitness" in stop.reason(0, 0, 3.0, 0)
    assert StopCondition().reason(10**9, 10**9, 1e9, 1e9) is None


def test_individual_rank_value():
    ind = Individual(0, None)
    assert ind.rank_value == float("-inf") and not ind.evaluated
    ind.fitness = 1.5
    assert ind.rank_value == 1.5


def test_state_round_trip_continues_identically():
    import json

    a = make(seed=4)
    for _ in range(3):
        evaluate_all_pending(a)
    half = [a.ask() for _ in range(5)]  # some out for evaluation when the state is taken
    state = json.loads(json.dumps(a.state_dict()))  # through JSON, as a checkpoint is stored
    b = GridTournament.from_state(a.template, a.breeder.mutator, state)
    assert len(b.line.waiting) == len(a.line.waiting) + len(a.line.out) and len(b.line.out) == 0
    for s in (a, b):
        for ind in half:
            s.tell(ind.id, analytic_fitness(ind.genome))
        for _ in range(3):
            evaluate_all_pending(s)
    assert a.tournaments == b.tournaments
    assert all(x.id == y.id and x.genome == y.genome and x.fitness == y.fitness
               for x, y in zip(a.grid.cells, b.grid.cells))
    assert a.best.id == b.best.id


def test_checkpoints_of_every_earlier_version_still_load(tmp_path):
    """Version 1 (cells with their values at the top as lists of floats) and version 2 (the
    same as base64 text of float64) give the same population as version 3 written now (cells
    as individual records), bit for bit; a version from the future is refused."""
    import base64
    import gzip
    import json

    from evofarm.server.run_store import CHECKPOINT, CHECKPOINT_VERSION, RunStore

    a = make(seed=5)
    for _ in range(2):
        evaluate_all_pending(a)
    state = a.state_dict()
    assert isinstance(state["cells"][0]["genome"]["values"], str) and CHECKPOINT_VERSION == 3
    v2 = json.loads(json.dumps(state))
    for ind in v2["cells"] + [v2["best"]]:
        ind["values"] = ind.pop("genome")["values"]
    v1 = json.loads(json.dumps(v2))
    for ind in v1["cells"] + [v1["best"]]:
        ind["values"] = [float(v) for v in np.frombuffer(base64.b64decode(ind["values"]), "<f8")]
    for version, old in ((1, v1), (2, v2), (3, json.loads(json.dumps(state)))):
        (tmp_path / CHECKPOINT).write_bytes(gzip.compress(json.dumps({"version": version, "strategy": old}).encode()))
        name, loaded, problem = RunStore(tmp_path).checkpoints()[0]
        assert problem is None, problem
        b = GridTournament.from_state(a.template, a.breeder.mutator, loaded["strategy"])
        for x, y in zip(a.grid.cells, b.grid.cells):
            assert x.genome.values.tobytes() == y.genome.values.tobytes() and x.id == y.id and x.fitness == y.fitness
        assert a.best.genome.values.tobytes() == b.best.genome.values.tobytes()
    (tmp_path / CHECKPOINT).write_bytes(gzip.compress(json.dumps({"version": 4, "strategy": v2}).encode()))
    assert "version 4" in RunStore(tmp_path).checkpoints()[0][2]


def test_a_state_snapshot_does_not_change_as_the_run_goes_on():
    """A state taken for a checkpoint is a snapshot: it shares nothing with the live population."""
    import json

    s = make(seed=6)
    evaluate_all_pending(s)
    snapshot = s.state_dict()
    before = json.dumps(snapshot)
    for _ in range(4):
        evaluate_all_pending(s)
    assert s.tournaments > snapshot["steps"]
    assert json.dumps(snapshot) == before


# What a darwin-e16 run with seed 11 holds in its first 4,484 tournaments (the test below), as
# evofarm has made it since its first commit: a run's journal replays, and a seed redoes a run,
# only while this stays the same. A change that alters it changes every run's meaning.
STREAM_DIGEST = "a6050177b1ad2ed5ce9e039977233549c0bd58071a364a5fff0053d35a8e57b9"


@pytest.mark.parametrize("deferred", [False, True], ids=["one_by_one", "deferred"])
def test_a_seeded_run_makes_the_same_tournaments_as_every_earlier_version(deferred):
    """Told one by one, or a few at a time inside `deferring` as the server tells a report's
    results (their offspring made in one pass at the end): the same stream, bit for bit."""
    import contextlib
    import hashlib
    from dataclasses import replace

    from evofarm.common.experiment import load_experiment
    from evofarm.robots import catalog
    from evofarm.server.runner import fresh_strategy

    exp = load_experiment("darwin-e16", catalog())
    s = fresh_strategy(replace(exp, evolution=replace(exp.evolution, seed=11)))
    noise, digest = np.random.default_rng(0), hashlib.sha256()
    for _ in range(3000):  # a few out at once, told in turn; fitness pushes genomes to their bounds
        batch = [s.ask() for _ in range(min(3, len(s.line.waiting)))]
        with s.breeder.deferring() if deferred else contextlib.nullcontext():
            told = [s.tell(ind.id, float(np.sum(ind.genome.values)) + float(noise.normal())) for ind in batch]
        for t in (t for outcome in told for t in outcome.steps):
            digest.update(repr((t.number, t.field("anchor"), tuple(t.field("winners")), tuple(t.field("losers")))).encode())
            for o in t.offspring:
                digest.update(repr((o.id, o.cell, o.parent)).encode() + o.genome.values.tobytes())
    assert s.tournaments == 4484
    assert digest.hexdigest() == STREAM_DIGEST


def test_deferred_offspring_are_made_when_the_block_ends_or_when_asked_for():
    s = make(seed=4, rows=2, cols=2)  # one window: the fourth result holds a tournament
    inds = [s.ask() for _ in range(4)]
    with s.breeder.deferring():
        told = [s.tell(ind.id, float(k)) for k, ind in enumerate(inds)]
        children = [o.genome for o in told[-1].steps[0].offspring]
        assert all(np.isnan(c.values).all() for c in children)  # drawn, not yet made
        state = s.state_dict()  # a snapshot makes them first
        assert all(np.isfinite(c.values).all() for c in children)
    assert [ind["id"] for ind in state["cells"]] == [c.id for c in s.grid.cells]
    inds = [s.ask() for _ in range(2)]  # the two offspring
    with s.breeder.deferring():
        for ind in inds:
            s.tell(ind.id, 10.0)
        assert s.ask() is not None  # someone is pending: its genome is made before it goes out
        assert all(np.isfinite(c.genome.values).all() for c in s.grid.cells)


def test_a_first_population_drawn_around_a_start_genome():
    """evolution.init = "around" (seed 000's GA starts from a sine fit): each mutable locus a
    Gaussian of spread x its range about the start, clipped; immutable loci at the start's."""
    mutable = np.ones(N_LOCI, bool)
    mutable[0] = False
    start = np.zeros(N_LOCI)
    start[0], start[-1] = 0.3, 0.95
    t = GenomeTemplate(np.full(N_LOCI, -1.0), np.full(N_LOCI, 1.0), mutable, "t", start=start)
    s = GridTournament(t, ConservativeGaussMutator(), 7, 8, np.random.default_rng(3), init="around", spread=0.05)
    values = np.array([c.genome.values for c in s.cells()])
    assert np.all(values[:, 0] == 0.3), "immutable: the start's"
    assert 0.09 < np.std(values[:, 1:-1]) < 0.11 and abs(np.mean(values[:, 1:-1])) < 0.01  # 0.05 x the range of 2
    assert np.any(values[:, -1] == 1.0) and np.all(values[:, -1] <= 1.0), "clipped to the range"
    again = GridTournament(t, ConservativeGaussMutator(), 7, 8, np.random.default_rng(3), init="around", spread=0.05)
    assert np.array_equal(values, [c.genome.values for c in again.cells()]), "seeded: the same population"
    at = GridTournament(t, ConservativeGaussMutator(), 7, 8, np.random.default_rng(3), init="start")
    assert all(np.array_equal(c.genome.values, t.start) for c in at.cells())
    with pytest.raises(ValueError, match="start genome"):
        GridTournament(GenomeTemplate(t.lo, t.hi, t.mutable, "t"), ConservativeGaussMutator(), 7, 8,
                       np.random.default_rng(0), init="around")

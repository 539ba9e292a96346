"""Quality diversity: the behaviour descriptors on records made by hand and on the real robot, and
the map-elites strategy (ribs' grid archive behind the ask/tell seam): filing, replacing,
refusing what the wire may bring, the minimal criterion, parents drawn from the elites, a
checkpoint that resumes to the unbroken run's archive, and on a real farm a kill -9 that does
the same."""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
import subprocess

import numpy as np
import pytest

from evofarm.common import descriptors as qd
from evofarm.common import fitness as fit
from evofarm.common.descriptors import Dim
from evofarm.common.errors import ConfigError
from evofarm.common.experiment import load_experiment as load
from evofarm.robots import catalog
from evofarm.common.genome import GenomeTemplate
from evofarm.common.mutation import ConservativeGaussMutator
from evofarm.server.selection import MapElites

FRAME = 0.032
T = GenomeTemplate(np.full(4, -1.0), np.full(4, 1.0), np.ones(4, bool), "t")
DIMS = [Dim("a", 0.0, 1.0), Dim("b", 0.0, 1.0)]


def record(n=100, touch=None, z=None, angles=None, reason=fit.TIME_LIMIT, x_end=0.0):
    positions = np.zeros((n + 1, 3))
    positions[:, 0] = np.linspace(0.0, x_end, n + 1)
    positions[:, 2] = 0.3 if z is None else z
    angles = np.zeros((n + 1, 2)) if angles is None else angles
    return fit.Record(positions, angles, np.array([1]), np.array([0, 1]), reason, FRAME, touch)


def test_descriptors_of_records_made_by_hand():
    n = 100
    touch = np.ones((n + 1, 2))
    touch[1:26, 0] = 0  # the right foot off for a quarter of the frames run
    assert qd.DutyFactor()(record(n, touch)) == [0.75, 1.0]
    z = np.full(n + 1, 0.3)
    z[50:] = 0.15
    mean, low = qd.TorsoHeight()(record(n, z=z))
    assert low == pytest.approx(0.5) and mean == pytest.approx((50 + 51 * 0.5) / 101)
    assert qd.FinalOffset()(record(n, x_end=1.25)) == [1.25, 0.0]
    assert qd.UprightTime()(record(n)) == [pytest.approx(3.2)]
    # A servo swinging at 1.5 Hz for 20 s: the gait analysis' period gives the frequency.
    t = np.arange(641) * FRAME
    swing = np.radians(10.0) * np.sin(2 * math.pi * 1.5 * t)
    (hz,) = qd.StepFrequency()(record(640, angles=np.column_stack([swing, 0 * swing])))
    assert hz == pytest.approx(1.5, rel=0.05)
    assert qd.StepFrequency()(record(100)) == [0.0], "no oscillation (and less than 6 s): 0 Hz"


def test_a_describer_clips_to_its_ranges_and_names_its_dimensions():
    d = qd.Describer(["final-offset", "upright-time"], qd.Setting(("foot",), 20.48))
    assert [x.name for x in d.dims] == ["offset_x", "offset_y", "upright_s"] and d.dims[2].hi == 20.48
    assert d(record(100, x_end=9.0)) == [5.0, 0.0, pytest.approx(3.2)]
    assert not d.reads_contacts and qd.Describer(["duty-factor"], qd.Setting(("l", "r"), 1.0)).reads_contacts
    with pytest.raises(ValueError, match="contacts"):
        qd.Describer(["duty-factor"], qd.Setting((), 1.0))


def archive(seed=1, **kw):
    return MapElites(T, ConservativeGaussMutator(), 2, 3, np.random.default_rng(seed), dims=DIMS, bins=(4,), **kw)


def tell(s, ind, fitness, descriptors, n=640):
    return s.tell(ind.id, fitness, {"descriptors": descriptors, "N": n})


def test_results_are_filed_by_descriptor_and_a_better_one_replaces_the_elite():
    s = archive()
    assert len(s.cells()) == 6 and len(s.line.waiting) == 6 and s.bins == [4, 4]
    a, b, c = s.ask(), s.ask(), s.ask()
    (step,) = tell(s, a, 1.0, [0.1, 0.1]).steps
    assert step.kind == "insertion" and step.field("status") == 2 and step.field("individual") == a.id
    (child,) = step.offspring
    assert child.parent == a.id, "the only elite is the parent"
    assert tell(s, b, 2.0, [0.2, 0.15]).steps[0].field("status") == 1, "the same cell, a better fitness"
    assert set(s.elites) == {b.id} and s.coverage() == 1 / 16 and s.qd_score() == 2.0
    assert tell(s, c, 0.5, [0.9, 0.9]).steps[0].field("archive_cell") != step.field("archive_cell")
    assert set(s.elites) == {b.id, c.id} and s.best.id == b.id
    grid = s.archive_grid()
    assert grid[0][0] == 2.0 and grid[3][3] == 0.5 and sum(v is not None for row in grid for v in row) == 2
    d = s.ask()
    assert tell(s, d, 0.1, [0.15, 0.1]).steps[0].field("status") == 0 and set(s.elites) == {b.id, c.id}


@pytest.mark.parametrize("dims", [DIMS, DIMS + [Dim("c", 0.0, 1.0), Dim("d", 0.0, 1.0)]], ids=["grid", "cvt"])
def test_a_result_the_strategy_does_not_offer_to_ribs_is_one_ribs_would_not_file(dims):
    """A cell's elite stays unless beaten: the strategy says so without asking ribs (faster), and
    ribs, asked anyway, agrees on every such result, ties included."""
    s = MapElites(T, ConservativeGaussMutator(), 2, 3, np.random.default_rng(1), dims=dims, bins=(4,), cvt_cells=20)
    rng, skipped, add = np.random.default_rng(2), 0, s._add

    def checked(ind, measures):
        nonlocal skipped
        status, index = add(ind, measures)
        if status == 0:
            before = s.archive.data()
            info = s.archive.add(ind.genome.values[None, :], np.array([ind.fitness]), np.array([measures]),
                                 ident=np.array([ind.id]))
            assert int(info["status"][0]) == 0 and np.array_equal(s.archive.data()["ident"], before["ident"])
            skipped += 1
        return status, index

    s._add = checked
    for _ in range(600):
        tell(s, s.ask(), float(np.round(rng.random(), 1)), [float(v) for v in rng.random(len(dims))])
    assert skipped > 300 and len(s.archive) == len(s.elites)


@pytest.mark.parametrize("bad", [None, [0.5], [0.5, 0.5, 0.5], [0.5, float("nan")], [0.5, 1.5], [True, 0.5],
                                 ["0.5", 0.5], {"a": 0.5}])
def test_descriptors_from_the_wire_that_are_not_a_vector_in_range_are_not_filed(bad):
    s = archive()
    ind = s.ask()
    (step,) = s.tell(ind.id, 5.0, {"descriptors": bad, "N": 640}).steps
    assert step.field("status") == 0 and step.field("archive_cell") == -1 and not s.elites and s.unfiled == 1
    assert s.best.id == ind.id, "an unfiled result still counts as evaluated"


def test_the_minimal_criterion_and_failed_results_keep_the_archive_empty_and_children_random():
    s = archive(min_frames=94)  # 3 s of 32 ms frames
    first = [s.ask() for _ in range(6)]
    tell(s, first[0], 9.0, [0.5, 0.5], n=93)
    s.tell_failed(first[1].id, "crashed")
    assert not s.elites and s.unfiled == 2
    assert all(not s.individual(i.id).parents for i in s.cells()), "no elite yet: the children are random"
    tell(s, first[2], 1.0, [0.5, 0.5], n=94)
    assert set(s.elites) == {first[2].id}


def sweep(s, results):
    """Tells ``results`` asks, each a fitness and descriptors from its genome (deterministic)."""
    for _ in range(results):
        ind = s.ask()
        v = ind.genome.values
        tell(s, ind, float(-np.sum(v ** 2)), [float((v[0] + 1) / 2), float((v[1] + 1) / 2)])


def test_children_come_from_elites_and_a_checkpoint_resumes_to_the_unbroken_runs_archive():
    unbroken = archive(seed=4)
    sweep(unbroken, 300)
    assert len(unbroken.elites) > 5 and unbroken.steps == 300
    parents = {unbroken.individual(c.id).parents for c in unbroken.cells()}
    assert all(p and p[0] < unbroken.next_id for p in parents)
    half = archive(seed=4)
    sweep(half, 137)
    resumed = MapElites.from_state(T, ConservativeGaussMutator(), json.loads(json.dumps(half.state_dict())))
    sweep(resumed, 163)
    assert sorted(resumed.elites) == sorted(unbroken.elites) and resumed.unfiled == unbroken.unfiled
    assert [(c, e.id, e.fitness) for c, e in resumed.elite_cells()] == [(c, e.id, e.fitness) for c, e in unbroken.elite_cells()]
    assert resumed.archive_grid() == unbroken.archive_grid() and resumed.progress() == unbroken.progress()


def test_a_cvt_archive_over_four_dimensions_resumes_to_the_unbroken_runs_archive():
    dims = [Dim(n, 0.0, 1.0) for n in "abcd"]

    def make():
        return MapElites(T, ConservativeGaussMutator(), 2, 3, np.random.default_rng(6), dims=dims, cvt_cells=40)

    def sweep4(s, results):
        for _ in range(results):
            ind = s.ask()
            v = (ind.genome.values + 1) / 2
            tell(s, ind, float(-np.sum(v ** 2)), [float(x) for x in v])

    unbroken, half = make(), make()
    assert np.array_equal(unbroken.archive.centroids, half.archive.centroids), "the seed decides the cells"
    sweep4(unbroken, 200)
    sweep4(half, 77)
    resumed = MapElites.from_state(T, ConservativeGaussMutator(), json.loads(json.dumps(half.state_dict())))
    sweep4(resumed, 123)
    assert len(unbroken.elites) > 5 and all(len(c) == 1 for c, _ in unbroken.elite_cells())
    assert [(c, e.id) for c, e in resumed.elite_cells()] == [(c, e.id) for c, e in unbroken.elite_cells()]
    grid = unbroken.archive_grid()
    assert len(grid) == len(grid[0]) == 10 and max(v for row in grid for v in row if v is not None) == unbroken.best.fitness


def test_experiments_that_cannot_make_an_archive_are_refused_by_field(tmp_path):
    from evofarm.server.runner import fresh_strategy

    def exp(body):
        path = tmp_path / "x.toml"
        path.write_text('preset = "darwin-e16"\n[evolution]\nstrategy = "map-elites"\n' + body)
        return load(str(path), catalog())

    with pytest.raises(ConfigError, match="evolution.descriptors"):
        exp("")
    with pytest.raises(ConfigError, match="evolution.descriptors.*no-such"):
        exp('descriptors = ["no-such"]\n')
    with pytest.raises(ConfigError, match="evolution.bins"):
        exp('descriptors = ["upright-time"]\nbins = [0]\n')
    with pytest.raises(ConfigError, match="2 numbers for 3 descriptor dimensions"):
        fresh_strategy(exp('descriptors = ["duty-factor", "upright-time"]\nbins = [4, 4]\n'))
    cvt = fresh_strategy(exp('descriptors = ["duty-factor", "final-offset"]\ncvt_cells = 50\n'))
    assert cvt.cvt and cvt.bins == [50] and len(cvt.dims) == 4, "more than 3 dimensions: a CVT archive"
    made = fresh_strategy(exp('descriptors = ["duty-factor", "upright-time"]\nmin_upright_s = 3.0\n'))
    assert [d.name for d in made.dims] == ["duty_contact_FootR", "duty_contact_FootL", "upright_s"]
    assert made.min_frames == 94 and made.bins == [10, 10, 10]


def test_the_robot_reports_descriptors_with_its_fitness():
    from evofarm.worker.evaluation import Evaluator

    exp = load("darwin-e16-me", catalog())
    ev = Evaluator(exp)
    try:
        out = ev.evaluate(exp.template().random(np.random.default_rng(2)).values).to_dict()
    finally:
        ev.close()
    duty_r, duty_l, hz = out["descriptors"]
    assert 0.0 <= duty_r <= 1.0 and 0.0 <= duty_l <= 1.0 and 0.0 <= hz <= 4.0
    assert duty_r + duty_l > 0, "a robot that starts standing touches the ground"
    assert "descriptors" not in _plain_result(), "an experiment without descriptors reports none"


def _plain_result():
    from evofarm.worker.evaluation import Evaluator

    exp = load("darwin-e16", catalog())
    ev = Evaluator(exp)
    try:
        return ev.evaluate(exp.template().random(np.random.default_rng(2)).values).to_dict()
    finally:
        ev.close()


def test_a_farm_killed_mid_run_resumes_to_the_unbroken_runs_archive(tmp_path):
    from .farm_helpers import killed_and_resumed

    exp = tmp_path / "me.toml"
    # 5 s evaluations: what is tested is the archive's resume, not the walk.
    exp.write_text('preset = "darwin-e16-me"\n[evolution]\nrows = 2\ncols = 3\n[simulation]\nframes = 160\n')
    resumed, unbroken = killed_and_resumed(tmp_path, exp, generations=80, kill_at_results=40, total=80,
                                           unit="insertions")
    assert resumed == unbroken

    def elites(run_dir):
        with gzip.open(run_dir / "checkpoint.json.gz") as f:
            state = json.load(f)["strategy"]
        return [(e["id"], e["fitness"], e["details"]["descriptors"]) for e in state["elites"]]

    assert len(elites(tmp_path / "unbroken")) > 5
    assert elites(tmp_path / "killed") == elites(tmp_path / "unbroken")

    # What a user reads of the archive: the CSV, any elite replayed by its cell, the heatmap.
    from .farm_helpers import EVOFARM

    def cli(*args):
        done = subprocess.run([EVOFARM, *args], capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
        return done.returncode, done.stdout, done.stderr

    run_dir = str(tmp_path / "unbroken")
    rc, text, _ = cli("export", run_dir, "--archive")
    table = list(csv.DictReader(io.StringIO(text)))
    assert rc == 0 and len(table) == len(elites(tmp_path / "unbroken"))
    row = max(table, key=lambda r: float(r["fitness"]))
    rc, text, _ = cli("replay", run_dir, "--cell", f"{row['index_0']},{row['index_1']},{row['index_2']}", "--json")
    replayed = json.loads(text)
    assert rc == 0 and replayed["id"] == int(row["id"]) and replayed["fitness"] == float(row["fitness"])
    assert replayed["descriptors"] == [float(row[k]) for k in ("duty_contact_FootR", "duty_contact_FootL", "step_hz")]
    rc, _, err = cli("replay", run_dir, "--cell", "0,0")
    assert rc == 2 and "--cell" in err and "3 indices" in err and "Traceback" not in err
    rc, text, _ = cli("plot", run_dir, "--out", str(tmp_path / "plots"))
    assert rc == 0 and (tmp_path / "plots" / "archive.png").stat().st_size > 5000
    assert (tmp_path / "plots" / "archive_curves.png").is_file()


def test_a_farm_status_carries_the_archive_and_a_forged_one_is_refused():
    from evofarm.common import wire

    from .dashboard.farm_state import farm_state

    def strategy(t, m, rows, cols, rng):
        return MapElites(t, m, rows, cols, rng, dims=DIMS, bins=(4, 5))

    status = farm_state(strategy=strategy)
    wire.check_status(status)
    assert status["archive"]["dims"] == [["a", 0.0, 1.0], ["b", 0.0, 1.0]] and len(status["archive"]["grid"][0]) == 5
    for forged in ({"grid": [[1.0], [1.0, 2.0]]}, {"grid": [[float("inf")] * 5] * 4}, {"grid": []},
                   {"dims": [["a", 1.0, 0.0]]}, {"dims": []}, {"coverage": "all"}):
        with pytest.raises(wire.ValidationError, match="archive"):
            wire.check_status({**status, "archive": {**status["archive"], **forged}})

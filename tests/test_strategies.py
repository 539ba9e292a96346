"""Selection strategies behind the `Strategy` seam: random search (the baseline); and a toy
robot, controller, fitness and strategy plugged in through their registries alone
(EVOFARM_PLUGINS), on a real farm."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from evofarm.common.genome import GenomeTemplate
from evofarm.common.mutation import ConservativeGaussMutator
from evofarm.server.selection import STRATEGIES, GridTournament, RandomSearch

from .farm_helpers import EVOFARM, endpoint, experiment_file, free_port

ROOT = Path(__file__).resolve().parents[1]
# The toy plug-in package of examples/, loaded from its folder as an installed one would be.
TOYS = {"EVOFARM_PLUGINS": "evofarm_toys", "PYTHONPATH": str(ROOT / "examples" / "toy-plugin")}


def template(n=6):
    return GenomeTemplate(np.full(n, -1.0), np.full(n, 1.0), np.ones(n, bool), "t")


def run(*args, env=None, timeout=300):
    return subprocess.run([EVOFARM, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL,
                          env={**os.environ, **(env or {})})


def test_random_search_draws_every_candidate_afresh_and_keeps_the_best():
    s = RandomSearch(template(), ConservativeGaussMutator(), 3, 4, np.random.default_rng(5))
    grid = GridTournament(template(), ConservativeGaussMutator(), 3, 4, np.random.default_rng(5))
    assert [c.genome for c in s.cells()] == [c.genome for c in grid.cells()], "the grid's initial population"
    seen, best = [], None
    for k in range(60):
        ind = s.ask()
        fitness = -float(np.sum(ind.genome.values ** 2))
        out = s.tell(ind.id, fitness)
        (step,) = out.steps
        (child,) = step.offspring
        assert child.parent is None and step.kind == "draw" and step.number == k + 1
        assert s.individual(child.id).parents == () and ind.id not in {c.id for c in s.cells()}
        seen.append(ind.genome.values)
        best = fitness if best is None else max(best, fitness)
        assert s.best.fitness == best and out.new_best == (fitness == best and out.new_best)
    assert len({v.tobytes() for v in seen}) == 60, "no candidate is a copy of another"
    assert s.steps == s.evaluations == 60 and len(s.line.waiting) == 12
    again = RandomSearch.from_state(template(), ConservativeGaussMutator(), json.loads(json.dumps(s.state_dict())))
    a, b = s.ask(), again.ask()
    assert a.id == b.id and a.genome == b.genome
    ra, rb = s.tell(a.id, 1.0), again.tell(b.id, 1.0)
    assert ra.steps[0].record() == rb.steps[0].record() and s.progress() == again.progress()


def test_darwin_e16_random_runs_resumes_and_replays(tmp_path):
    run_dir = tmp_path / "rs"
    done = run("run", "darwin-e16-random", "--max-evaluations", "500", "--workers", "2", "--seed", "5",
               "--run-dir", str(run_dir), "--listen", endpoint(free_port()))
    assert done.returncode == 0, done.stderr[-2000:]
    assert "500 evaluations reached" in done.stdout
    assert "checkpoint written at 500 draws" in (run_dir / "events.log").read_text()
    best = json.loads((run_dir / "best.json").read_text())
    assert best["parents"] == [] and best["at_tournament"] >= 1
    replayed = run("replay", str(run_dir), "--json")
    assert replayed.returncode == 0, replayed.stderr[-2000:]
    assert json.loads(replayed.stdout)["fitness"] == best["fitness"]
    resumed = run("run", str(run_dir), "--max-evaluations", "600", "--workers", "2", "--listen", endpoint(free_port()))
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "resumed at 500 draws" in (run_dir / "events.log").read_text()
    population = run("export", str(run_dir), "--population")
    assert population.returncode == 0, population.stderr[-2000:]
    exported = json.loads(population.stdout)
    assert exported["unit"] == "draws" and len(exported["cells"]) == 56 and exported["evaluations"] >= 600
    first = run("export", str(run_dir), "--id", "3")  # an initial candidate, long replaced: from the seeded start
    assert first.returncode == 0 and json.loads(first.stdout)["id"] == 3
    drawn = run("export", str(run_dir), "--id", "100")  # a drawn one: from the journal's draws
    assert drawn.returncode == 0 and json.loads(drawn.stdout)["parents"] == []


def test_a_robot_a_controller_a_fitness_and_a_strategy_plugged_in_through_their_registries_alone_run_a_real_farm(
        tmp_path):
    from evofarm.common.controller import CONTROLLERS
    from evofarm.common.fitness import FITNESSES
    from evofarm.robots import ROBOTS

    toys = {"toy-best-copies", "toy-sines", "toy-quad", "toy-forward"}
    assert not toys & {*STRATEGIES, *CONTROLLERS, *ROBOTS, *FITNESSES}  # only the farm's processes load them
    exp = experiment_file(tmp_path, "toy", """
        [robot]
        name = "toy-quad"
        legs = "stand"
        arms = "none"
        [controller]
        kind = "toy-sines"
        inputs = ["gyro_y"]
        outputs = ["HipFL", "HipFR", "HipBL", "HipBR"]
        [fitness]
        version = "toy-forward"
        h_min = 0.0
        cod_speed = 0.0
        [evolution]
        strategy = "toy-best-copies"
        parent = "own"
        rows = 3
        cols = 4
        [toy_sines]
        period_s = 0.4
    """)
    env = TOYS
    run_dir = tmp_path / "toy-run"
    done = run("run", exp, "--max-evaluations", "120", "--workers", "1", "--run-dir", str(run_dir),
               "--listen", endpoint(free_port()), env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    events = (run_dir / "events.log").read_text()
    assert "120 evaluations reached" in events and "copies" in events and "failed" not in events
    stored = (run_dir / "experiment.toml").read_text()  # the plug-ins' own settings, kept with the run
    assert 'parent = "own"' in stored and "[toy_sines]\nperiod_s = 0.4" in stored
    replayed = run("replay", str(run_dir), "--json", env=env)
    assert replayed.returncode == 0, replayed.stderr[-2000:]
    best = json.loads((run_dir / "best.json").read_text())
    assert json.loads(replayed.stdout)["fitness"] == best["fitness"] and len(best["genome"]["values"]) == 8
    assert set(best["details"]) >= {"forward", "height"}, "every component travels with the result"
    shown = run("replay", str(run_dir), env=env)
    assert shown.returncode == 0 and "forward" in shown.stdout and "height" in shown.stdout, shown.stderr[-2000:]
    assert json.loads((run_dir / "plugins.json").read_text()) == ["evofarm_toys"]
    unplugged = run("replay", str(run_dir))  # the run directory says which plug-in it needs
    assert unplugged.returncode == 2 and unplugged.stderr.count("\n") == 1, unplugged.stderr
    assert "evofarm_toys" in unplugged.stderr and "EVOFARM_PLUGINS=evofarm_toys" in unplugged.stderr
    without = run("run", exp, "--max-evaluations", "10", "--listen", endpoint(free_port()))
    assert without.returncode == 2 and "robot.name" in without.stderr and "darwin-op" in without.stderr
    assert "Traceback" not in without.stderr


@pytest.mark.parametrize("extra, words", [
    ("[toy_sines]\nperiod_s = 0.0\n", "toy_sines.period_s = 0.0: a number >= 0.05 and <= 10.0"),
    ("[toy_sines]\nperiod = 1.0\n", "toy_sines.period = 1.0: a known key: period_s"),
    ('[evolution]\nparent = "worst"\n', "evolution.parent = 'worst': one of 'best', 'own'"),
    ("[evolution]\noffspring = 7\n", "a setting of strategy es, not of toy-best-copies (its own: parent)"),
])
def test_a_plug_ins_own_settings_are_validated_by_presets_as_by_run(tmp_path, extra, words):
    """A toy controller's section and a toy strategy's setting of their own, declared in the
    plug-in alone: `presets FILE` refuses a bad value of them in one line, as `run` does."""
    path = tmp_path / "bad.toml"
    path.write_text('preset = "toy-walk"\n' + extra)
    for args in (["presets", str(path)], ["run", str(path), "--workers", "1", "--max-evaluations", "1",
                                          "--listen", endpoint(free_port()), "--run-dir", str(tmp_path / "run")]):
        done = run(*args, env=TOYS)
        assert done.returncode == 2 and done.stderr.count("\n") == 1 and words in done.stderr, (args[0], done.stderr)
    assert not (tmp_path / "run").exists()


def test_a_plug_ins_section_belongs_to_its_kind(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('preset = "darwin-e16"\n[toy_sines]\nperiod_s = 1.0\n')
    done = run("presets", str(path), env=TOYS)
    assert done.returncode == 2 and "a section only with controller.kind = 'toy-sines'" in done.stderr, done.stderr
    path.write_text('preset = "darwin-e16"\n[evolution]\nparent = "own"\n')
    done = run("presets", str(path), env=TOYS)
    assert done.returncode == 2 and "a setting of strategy toy-best-copies, not of grid-tournament" in done.stderr
    fields = run("presets", "--fields", env=TOYS)  # the field reference is assembled from the registries
    assert fields.returncode == 0 and "| `toy_sines.period_s` | `0.64` | the swing's period (s) |" in fields.stdout
    assert '### `evolution.strategy = "toy-best-copies"`' in fields.stdout and "`evolution.parent`" in fields.stdout
    assert "toy_sines" not in run("presets", "--fields").stdout


def test_a_strategy_that_raises_in_the_servers_loop_ends_the_server_instead_of_hanging_it(procs, tmp_path):
    """A plug-in's bug that raises in the server's loop (outside a message's handler, which logs
    and goes on) used to leave the server alive for ever after its traceback: the shutdown raised
    again before the session was closed, and Zenoh's threads kept the process. Now it prints the
    traceback and exits (`run` and `server` share that path)."""
    from .farm_helpers import Proc, workers

    exp = experiment_file(tmp_path, "breaks", """
        preset = "darwin-e16"
        [evolution]
        strategy = "toy-breaks"
    """)
    port = free_port()
    srv = Proc(["server", exp, "--farm", "breaks", "--run-dir", str(tmp_path / "r"), "--listen", endpoint(port)],
               tmp_path, "server", env={"EVOFARM_PLUGINS": "tests.plugins.broken_strategy", "PYTHONPATH": str(ROOT)})
    procs.append(srv)
    workers(procs, tmp_path, port, 1)
    assert srv.wait(60) != 0 and "toy strategy bug" in srv.text()
    assert (tmp_path / "r" / "journal.bin").stat().st_size > 0, "the results before the bug are on disk"


def test_a_plug_in_ships_presets_and_one_that_cannot_load_here_is_said_not_fatal(tmp_path):
    with_all = TOYS
    listed = run("presets", env=with_all)
    assert listed.returncode == 0 and listed.stderr == "", listed.stderr
    names = [line.split()[0] for line in listed.stdout.splitlines()]
    assert "toy-walk" in names and "darwin-e16" in names
    shown = run("presets", "toy-walk", env=with_all)
    assert shown.returncode == 0 and 'strategy = "toy-best-copies"' in shown.stdout, shown.stderr
    # The presets' plug-in without the plug-ins its preset names: the others are listed, exit 0.
    alone = run("presets", env={"EVOFARM_PLUGINS": "tests.plugins.toy_presets_only", "PYTHONPATH": str(ROOT)})
    assert alone.returncode == 0 and "darwin-e16 " in alone.stdout and "toy-walk" not in alone.stdout
    assert alone.stderr.count("\n") == 1 and "toy-walk" in alone.stderr and "toy-quad" in alone.stderr, alone.stderr
    assert "Traceback" not in alone.stderr
    done = run("run", "toy-walk", "--max-evaluations", "12", "--workers", "1", "--run-dir", str(tmp_path / "r"),
               "--listen", endpoint(free_port()), env=with_all)
    assert done.returncode == 0, done.stderr[-2000:]

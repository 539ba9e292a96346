"""replay, export and plot on a real finished run directory."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess

import pytest

from evofarm.common import versions
from evofarm.server import journal

from .farm_helpers import EVOFARM, endpoint, free_port

pytestmark = pytest.mark.farm


def cli(*args, env=None):
    return subprocess.run([EVOFARM, *map(str, args)], capture_output=True, text=True, timeout=180,
                          stdin=subprocess.DEVNULL, env=env)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("cmds") / "run"
    done = cli("run", "darwin-e16", "--workers", "2", "--max-evaluations", "200", "--listen", endpoint(free_port()),
               "--run-dir", path, "--seed", "11")
    assert done.returncode == 0, done.stderr[-2000:]
    return path


def test_replay_recomputes_the_stored_fitness_exactly(run_dir):
    done = cli("replay", run_dir, "--best", "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    best = json.loads((run_dir / "best.json").read_text())
    assert result["fitness"] == best["fitness"] and result["id"] == best["id"]
    for key in ("alpha", "beta", "delta", "Delta", "tau", "N", "P", "reason"):
        assert key in result
    assert done.stderr == ""


def test_replay_says_when_the_stored_fitness_came_from_other_code(run_dir, tmp_path):
    copy = tmp_path / "older"
    shutil.copytree(run_dir, copy)
    best = json.loads((copy / "best.json").read_text())
    (copy / "best.json").write_text(json.dumps({**best, "fitness": best["fitness"] + 1.0}))  # as an older version left it
    done = cli("replay", copy, "--best")
    assert done.returncode == 0, done.stderr
    assert "the stored fitness differs" in done.stdout
    assert "differs" not in cli("replay", run_dir, "--best").stdout


def test_a_run_of_another_evaluation_version_is_named_by_replay_and_resume(run_dir, tmp_path):
    copy = tmp_path / "older"
    shutil.copytree(run_dir, copy)
    records = journal.read(copy / "journal.bin").records
    assert [r.get("evaluation") for r in records if r["k"] == "run"] == [versions.EVALUATION]
    (copy / "journal.bin").unlink()
    older = journal.Journal(copy / "journal.bin")
    for r in records:  # the same run as an older evofarm left it: its session recorded version 1
        older.append({**r, "evaluation": 1} if r["k"] == "run" else r)
    older.close()
    done = cli("replay", copy, "--best")
    assert done.returncode == 0, done.stderr
    assert f"evaluated with evaluation version 1; this evofarm's is {versions.EVALUATION}" in done.stdout
    resumed = cli("server", copy, "--listen", endpoint(free_port()), "--max-evaluations", "1")  # past its stop: ends at once
    assert resumed.returncode == 0, resumed.stderr
    assert "not comparable bit for bit" in (copy / "events.log").read_text()
    assert "evaluation version" not in cli("replay", run_dir, "--best").stdout


def test_replay_of_a_replaced_individual_and_its_trace(run_dir, tmp_path):
    trace = tmp_path / "t.csv"
    done = cli("replay", run_dir, "--id", 60, "--trace", trace)  # an early offspring, long replaced or not
    assert done.returncode == 0, done.stderr
    assert "individual 60" in done.stdout
    rows = list(csv.reader(open(trace)))
    assert rows[0][:5] == ["frame", "time", "x", "y", "z"] and "LegLowerR" in rows[0]
    assert rows[1][0] == "0" and float(rows[1][1]) == 0.0


def test_replay_gif_is_small_and_animated(run_dir, tmp_path):
    from PIL import Image

    gif = tmp_path / "best.gif"
    done = cli("replay", run_dir, "--gif", gif)
    assert done.returncode == 0, done.stderr
    im = Image.open(gif)
    assert im.format == "GIF" and im.n_frames >= 2 and gif.stat().st_size < 1_000_000


def test_replay_gui_without_a_display_says_so(run_dir):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    done = cli("replay", run_dir, "--gui", env=env)
    assert done.returncode == 1 and "needs a display" in done.stderr and done.stderr.count("\n") == 1


def test_export_best_id_and_population(run_dir, tmp_path):
    best = json.loads(cli("export", run_dir, "--best").stdout)
    assert best["id"] == json.loads((run_dir / "best.json").read_text())["id"]
    one = json.loads(cli("export", run_dir, "--id", 0).stdout)
    assert one["id"] == 0 and len(one["genome"]["values"]) == 385
    out = tmp_path / "pop.json"
    assert cli("export", run_dir, "--population", "--out", out).returncode == 0
    pop = json.loads(out.read_text())
    assert len(pop["cells"]) == 56
    assert {"row", "col", "id", "fitness", "parents", "genome"} <= set(pop["cells"][0])
    assert sorted((c["row"], c["col"]) for c in pop["cells"]) == [(r, c) for r in range(7) for c in range(8)]


def test_plot_writes_the_figures(run_dir, tmp_path):
    done = cli("plot", run_dir, "--out", tmp_path / "plots")
    assert done.returncode == 0, done.stderr
    for name in ("fitness.png", "throughput.png", "best_path.png", "best_traces.png", "best_gait.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 5000


def test_bad_run_directory_and_id_are_one_line_and_status_2(run_dir, tmp_path):
    for args in (("replay", tmp_path / "nothing"), ("export", run_dir, "--id", 10**6)):
        done = cli(*args)
        assert done.returncode == 2 and done.stderr.count("\n") == 1 and "Traceback" not in done.stderr

"""Studies: the statistics against scipy's, the study file's checks, behaviours on replayed
individuals, and `evofarm study` end to end with real farms (router, servers, workers), run
again, and killed with -9 and started again."""

from __future__ import annotations

import csv
import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest, fisher_exact, mannwhitneyu

from evofarm.common.experiment import load_experiment
from evofarm.robots import catalog
from evofarm.study.behaviours import WALKS, Behaviour
from evofarm.study.stats import holm, pairwise, per_experiment, summary_markdown, wilson
from evofarm.worker.replay import gait_of, replay

from .farm_helpers import endpoint, free_port

ROOT = Path(__file__).resolve().parent.parent
EVOFARM = str(Path(sys.executable).with_name("evofarm"))


def rows_of(table: dict[str, list[tuple[float, bool]]]) -> list[dict]:
    return [{"experiment": e, "best_fitness": f, "distance_m": f / 10, "walks": w}
            for e, runs in table.items() for f, w in runs]


TABLE = {  # a hand-made table: three experiments' best fitness and whether each run walked
    "H3": [(12.0, False), (14.5, False), (13.1, False), (15.2, False), (11.9, False), (13.3, False)],
    "H5": [(18.2, True), (16.0, False), (21.4, True), (15.5, False), (17.7, False), (19.9, True)],
    "H10": [(16.1, False), (14.0, False), (22.3, True), (13.8, False), (18.4, False)],
}


def test_the_statistics_are_scipys_on_a_hand_made_table():
    rows = rows_of(TABLE)
    names = list(TABLE)
    summary = {e["experiment"]: e for e in per_experiment(rows, names, ["walks"])}
    assert summary["H5"]["runs"] == 6 and summary["H5"]["walks"] == 3
    assert summary["H5"]["fitness_median"] == pytest.approx(np.median([r[0] for r in TABLE["H5"]]))
    ci = binomtest(3, 6).proportion_ci(method="wilson")
    assert summary["H5"]["walks_ci"] == pytest.approx((ci.low, ci.high))
    assert wilson(5, 20) == pytest.approx((0.1119, 0.4687), abs=1e-4)  # the Wilson interval by hand
    pairs = {(p["a"], p["b"]): p for p in pairwise(rows, names, ["walks"])}
    assert set(pairs) == {("H3", "H5"), ("H3", "H10"), ("H5", "H10")}
    raw = {}
    for (a, b), p in pairs.items():
        u = mannwhitneyu([r[0] for r in TABLE[a]], [r[0] for r in TABLE[b]], alternative="two-sided")
        assert (p["U"], p["p"]) == (u.statistic, u.pvalue)
        ka, kb = (sum(w for _, w in TABLE[x]) for x in (a, b))
        odds, fp = fisher_exact([[ka, len(TABLE[a]) - ka], [kb, len(TABLE[b]) - kb]])
        assert p["walks_p"] == fp and (p["walks_odds"] == odds or (np.isnan(odds) and np.isnan(p["walks_odds"])))
        raw[(a, b)] = u.pvalue
    ordered = sorted(raw, key=raw.get)  # Holm: the k-th smallest p times (m - k + 1), kept monotone
    expected, running = {}, 0.0
    for k, key in enumerate(ordered):
        running = max(running, (3 - k) * raw[key])
        expected[key] = min(1.0, running)
    assert {k: p["p_holm"] for k, p in pairs.items()} == pytest.approx(expected)
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    text = summary_markdown("t", rows, names, ["walks"], 17, groups=(("H5+", ("H5", "H10")),))
    assert "| H5 | 6 | 3/6 [" in text and "17 of 17 runs finished" in text and "| H5+ | 11 | 4/11 [" in text
    # A further column compared as best fitness is (rows without it left out), and one no row has.
    rows[0]["distance_m"] = None
    text = summary_markdown("t", rows, names, ["walks"], 17, compare=("distance_m", "f_r"))
    u = mannwhitneyu([f / 10 for f, _ in TABLE["H3"][1:]], [f / 10 for f, _ in TABLE["H5"]], alternative="two-sided")
    assert f"| H3 | H5 | {u.statistic:.1f} | {u.pvalue:.4g} |" in text and "| H3 | 5 | " in text
    assert "distance_m: median [Q1, Q3]" in text and "(no finished run's row has f_r)" in text


@pytest.mark.sim
def test_a_walking_best_counts_as_walking_and_a_lunge_does_not():
    """The DARwIn-OP's own gait (the fidelity gate's walker) walks; run-v5's best, which lunges
    0.3 m and falls, does not, though it meets a condition-free behaviour."""
    walk = load_experiment("darwin-walk", catalog())
    record = {"genome": walk.template().random(np.random.default_rng(0)).to_wire()}
    result = replay(walk, record)
    assert WALKS.shown_by(result.reason, gait_of(walk, result))
    lunge_dir = ROOT / "tests" / "data" / "run-v5"
    e16 = load_experiment(str(lunge_dir / "experiment.toml"), catalog())
    lunge = replay(e16, json.loads((lunge_dir / "best.json").read_text()))
    gait = gait_of(e16, lunge)
    assert not WALKS.shown_by(lunge.reason, gait) and gait.distance_m > 0.1
    assert Behaviour("anything").shown_by(lunge.reason, gait)
    up = Behaviour.from_table("up5", {"min_up_s": 5})
    assert up.shown_by(result.reason, gait_of(walk, result)) and not up.shown_by(lunge.reason, gait)


def study(args, timeout=600, **kw):
    return subprocess.run([EVOFARM, "study", *args], capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL, **kw)


@pytest.mark.parametrize("body, field", [
    ("replicates = 0\n[stop]\nevaluations = 5\n[[experiments]]\npreset = 'darwin-e16'\n", "replicates"),
    ("[stop]\n[[experiments]]\npreset = 'darwin-e16'\n", "stop"),
    ("[stop]\nevaluations = 5\n[[experiments]]\npreset = 'nosuch'\n", "nosuch"),
    ("[stop]\nevaluations = 5\n[[experiments]]\npreset = 'darwin-e16'\n[behaviours.w]\nfalls = true\n", "behaviours.w.falls"),
    ("[stop]\nevaluations = 5\n[[experiments]]\npreset = 'darwin-e16'\n[groups]\ng = ['e99']\n", "groups.g"),
    ("compare = ['f r']\n[stop]\nevaluations = 5\n[[experiments]]\npreset = 'darwin-e16'\n", "compare"),
    ("[stop]\nevaluations = 5\n[[experiments]]\npreset = 'darwin-e16'\nfrom = 'later'\n", "experiments[0].from"),
    ("[stop]\nevaluations = 5\n[[experiments]]\npreset = 'darwin-e16'\n[[experiments]]\npreset = 'darwin-e17'\n"
     "from = 'darwin-e16'\n", "same network"),
])
def test_a_mistake_in_a_study_file_is_named_and_nothing_starts(tmp_path, body, field):
    f = tmp_path / "s.toml"
    f.write_text(body)
    done = study([str(f), "--dir", str(tmp_path / "d")], timeout=60)
    assert done.returncode == 2, done.stderr
    assert field in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("path", sorted((ROOT / "studies").glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_study_loads_with_its_experiments(path):
    """A study file is read when it starts, hours before its last experiment would run: each one
    shipped, and every experiment file it names, must load."""
    from evofarm.study.spec import load_study

    plan = load_study(path)
    assert plan.experiments


def test_the_time_left_of_a_resumed_study_is_its_work_left_at_this_sessions_pace(tmp_path):
    """A study resumed with two runs nearly done: they end within minutes, which says nothing of
    how long the next two will take (3,000 tournaments each). The estimate is the tournaments left
    over those done since the start; a line still being written is left out."""
    import io

    from evofarm.study.spec import load_study
    from evofarm.study.supervisor import StudyRun

    f = tmp_path / "s.toml"
    f.write_text('name = "eta"\nreplicates = 4\n[stop]\ntournaments = 3000\n'
                 '[[experiments]]\nname = "a"\npreset = "darwin-e16"\n')
    plan = load_study(f)
    out = io.StringIO()
    sup = StudyRun(plan, tmp_path / "d", out)
    sup._load()
    farms = [p.farm for p in plan.runs()]
    runs = tmp_path / "d" / "runs"

    def progress(farm, header, *rows, torn=""):
        (runs / farm).mkdir(parents=True, exist_ok=True)
        lines = [header] + [f"{s},{2 * s},50.0,40.0,{s / 10}" for s in rows]
        (runs / farm / "stats.csv").write_text("\n".join(lines) + "\n" + torn)

    progress(farms[0], "steps,evaluations,max_fitness,mean_fitness,wall_time_s", 2940)
    progress(farms[1], "tournaments,evaluations,max_fitness,mean_fitness", 2940)  # an older evofarm's file
    sup._progress()
    assert "min left" not in out.getvalue()  # nothing done yet in this session: no pace
    for farm in farms[:2]:
        sup.state[farm].update(state="finished", row={"evaluations": 6000, "tournaments": 3000})
    progress(farms[2], "steps,evaluations,max_fitness,mean_fitness,wall_time_s", 56, 112, torn="168,33")
    sup.started = time.monotonic() - 600.0  # 10 minutes into this session
    sup._progress()
    line = out.getvalue().splitlines()[-1]
    assert "2/4 runs done" in line and "12224 evaluations" in line, line
    # 60 + 60 + 112 tournaments in 600 s; 2,888 + 3,000 left: about 254 minutes.
    minutes = float(line.split("~")[1].split(" min")[0])
    assert minutes == pytest.approx((2888 + 3000) * 600 / 232 / 60, abs=1), line


def read_rows(directory: Path) -> list[dict]:
    return list(csv.DictReader(open(directory / "runs.csv")))


@pytest.mark.sim
def test_the_smoke_study_writes_its_tables_and_figures_and_a_second_start_does_nothing(tmp_path):
    d = tmp_path / "smoke"
    done = study(["studies/smoke.toml", "--workers", "2", "--dir", str(d), "--listen", endpoint(free_port())], cwd=ROOT)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    rows = read_rows(d)
    assert sorted((r["experiment"], r["seed"]) for r in rows) == [("e14", "1"), ("e14", "2"), ("e16", "1"), ("e16", "2")]
    assert all(int(r["evaluations"]) >= 80 and float(r["best_fitness"]) == float(r["stored_fitness"]) for r in rows)
    assert {"walks", "walks_first_tournament", "stands", "distance_m", "alpha", "reason", "start_fitness"} <= set(rows[0])
    assert rows[0]["unit"] == "tournaments"
    summary = (d / "summary.md").read_text()
    assert "4 of 4 runs finished" in summary and "Mann-Whitney" in summary and "| e16 | 2 |" in summary
    for png in ("best_fitness.png", "behaviours.png", "fitness_curves.png"):
        assert (d / png).read_bytes()[:4] == b"\x89PNG"
    assert done.stdout.count("finished: best") == 4 and "[####################] 4/4 runs done" in done.stdout
    assert all(float(r["start_fitness"]) <= float(r["best_fitness"]) for r in rows)
    before = {p.name: p.stat().st_mtime_ns for p in d.iterdir() if p.is_file()}
    again = study(["studies/smoke.toml", "--workers", "2", "--dir", str(d), "--listen", endpoint(free_port())], cwd=ROOT)
    assert again.returncode == 0 and "all 4 runs ended" in again.stdout
    assert {p.name: p.stat().st_mtime_ns for p in d.iterdir() if p.is_file()} == before
    # The tables again from the run directories, with two more columns compared: the same rows.
    f = tmp_path / "smoke.toml"
    f.write_text('compare = ["alpha", "start_fitness"]\n' + (ROOT / "studies" / "smoke.toml").read_text())
    report = study([str(f), "--dir", str(d), "--report"])
    assert report.returncode == 0 and "tables of 4 of 4 runs" in report.stdout, report.stdout + report.stderr
    assert without_wall_time(read_rows(d)) == without_wall_time(rows)
    summary = (d / "summary.md").read_text()
    assert "alpha: median [Q1, Q3]" in summary and "start_fitness: median [Q1, Q3]" in summary
    with open(d / "study.lock", "a+") as held:  # as a running supervisor holds it
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        busy = study([str(f), "--dir", str(d), "--report"])
    assert busy.returncode == 1 and "in use by another" in busy.stderr and "Traceback" not in busy.stderr


@pytest.mark.sim
def test_a_studys_second_stage_starts_from_the_first_stages_run_of_its_seed(tmp_path):
    from evofarm.server.runner import read_run

    f = tmp_path / "stages.toml"
    f.write_text("name = 'st'\n[stop]\nevaluations = 60\n[[experiments]]\nname = 'one'\npreset = 'darwin-e16'\n"
                 "[[experiments]]\nname = 'two'\npreset = 'darwin-e16-f5'\nfrom = 'one'\n")
    d = tmp_path / "st"
    done = study([str(f), "--workers", "2", "--dir", str(d), "--listen", endpoint(free_port())])
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert done.stdout.index("run st-one-s1 finished") < done.stdout.index("run st-two-s1 started")
    one, two = read_run(d / "runs" / "st-one-s1"), read_run(d / "runs" / "st-two-s1")
    assert [g.values.tolist() for g in two.first] == [c.genome.values.tolist() for c in one.strategy.cells()]
    assert sorted(r["experiment"] for r in read_rows(d)) == ["one", "two"]


def processes_mentioning(text: str) -> list[int]:
    found = []
    for pid in os.listdir("/proc"):
        try:
            if pid.isdigit() and text in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace"):
                found.append(int(pid))
        except OSError:
            pass
    return found


def without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


@pytest.mark.sim
def test_a_study_killed_with_9_leaves_no_farm_behind_and_resumes_to_an_unbroken_studys_table(tmp_path):
    """With one worker, results come back in the order they are handed out, so a study is
    reproducible: killed with -9 and started again, it keeps its finished runs, resumes the
    unfinished one, and ends with the table of a study that was never stopped."""
    f = tmp_path / "k.toml"
    f.write_text("name = 'k'\nreplicates = 3\nconcurrent = 1\n[stop]\nevaluations = 150\n"
                 "[[experiments]]\nname = 'e13'\npreset = 'darwin-e13'\n")
    unbroken = study([str(f), "--workers", "1", "--dir", str(tmp_path / "u"), "--listen", endpoint(free_port())])
    assert unbroken.returncode == 0, unbroken.stdout[-2000:] + unbroken.stderr[-2000:]
    d = tmp_path / "k"
    args = [EVOFARM, "study", str(f), "--workers", "1", "--dir", str(d), "--listen", endpoint(free_port())]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:  # the first run finished and the second has results
        state = json.loads((d / "study.json").read_text())["runs"] if (d / "study.json").is_file() else {}
        journal = d / "runs" / "k-e13-s2" / "journal.bin"
        if state.get("k-e13-s1", {}).get("state") == "finished" and journal.is_file() and journal.stat().st_size > 20000:
            break
        time.sleep(0.2)
    else:
        pytest.fail("the study never got to its second run")
    kept = json.loads((d / "study.json").read_text())["runs"]["k-e13-s1"]["row"]
    first.send_signal(signal.SIGKILL)
    first.wait()
    time.sleep(2)
    assert processes_mentioning(str(d)) == [], "the router, workers and server die with the study"
    second = study([str(f), "--workers", "1", "--dir", str(d), "--listen", endpoint(free_port())])
    assert second.returncode == 0, second.stdout[-2000:] + second.stderr[-2000:]
    assert "run k-e13-s2 resumed" in second.stdout and "k-e13-s1 started" not in second.stdout
    rows = {r["farm"]: r for r in read_rows(d)}
    assert sorted(rows) == ["k-e13-s1", "k-e13-s2", "k-e13-s3"]
    assert rows["k-e13-s1"]["best_fitness"] == str(kept["best_fitness"]), "a finished run is not redone"
    assert "resumed" in (d / "runs" / "k-e13-s2" / "events.log").read_text()
    assert without_wall_time(read_rows(d)) == without_wall_time(read_rows(tmp_path / "u"))

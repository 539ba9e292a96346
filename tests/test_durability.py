"""Durable runs with real processes and real files: torn and corrupt journals, a corrupt newest
checkpoint, a killed run's name; resume gives back the exact run. (Kill -9 at many moments and a
full disk are chaos campaigns: `tests/chaos/`.)"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from evofarm.server import journal as journal_mod
from evofarm.server.recovery import replay
from evofarm.server.run_store import RunStore
from evofarm.server.runner import fresh_strategy, resume_run

from .farm_helpers import EVOFARM, Proc, endpoint, free_port

pytestmark = pytest.mark.farm


def run(args, timeout=120):
    return subprocess.run([EVOFARM, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def journal_results(run_dir: Path) -> dict[int, float]:
    found = journal_mod.read(run_dir / "journal.bin")
    return {r["i"]: r["f"] for r in found.records if r.get("k") == "result"}


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A run of 300 evaluations, finished, with checkpoints."""
    tmp = tmp_path_factory.mktemp("finished")
    run_dir = tmp / "run"
    done = run(["run", "darwin-e16", "--workers", "2", "--max-evaluations", "300", "--listen", endpoint(free_port()),
                "--run-dir", str(run_dir), "--seed", "5"])
    assert done.returncode == 0, done.stderr[-2000:]
    return run_dir


def copy_run(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def resume_to(run_dir: Path, evaluations: int) -> subprocess.CompletedProcess:
    return run(["run", str(run_dir), "--workers", "2", "--max-evaluations", str(evaluations),
                "--listen", endpoint(free_port())])


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_a_damaged_journal_tail_is_reported_cut_off_and_the_run_goes_on(finished_run, tmp_path, damage):
    run_dir = copy_run(finished_run, tmp_path / "run")
    path = run_dir / "journal.bin"
    size = path.stat().st_size
    with open(path, "r+b") as f:
        if damage == "garbage":
            f.seek(0, 2)
            f.write(os.urandom(777))
        else:
            f.truncate(size - 13)  # mid-record: a power cut during a write
    tail = path.read_bytes()[journal_mod.read(path).good_bytes:]
    done = resume_to(run_dir, 400)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = [line for line in done.stderr.splitlines() if "moved to" in line]
    assert len(lines) == 1 and " WARNING " in lines[0], done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert "400 evaluations reached" in done.stdout
    assert journal_mod.read(path).problem is None
    assert (run_dir / "journal.bin.damaged-1").read_bytes() == tail, "the cut bytes are kept aside"


def test_reading_resumes_after_a_damaged_record_with_a_lost_one_in_its_place(tmp_path):
    path = tmp_path / "journal.bin"
    recs = [{"k": "result", "i": n, "f": float(n), "d": {}, "w": "w", "t": 0.0} for n in range(6)]
    frames = [journal_mod.frame(r) for r in recs]
    starts = [sum(map(len, frames[:n])) for n in range(6)]
    data = bytearray(b"".join(frames))
    data[starts[2] + 11] ^= 0x01  # in record 2's payload
    data[starts[4] + 1] ^= 0x80  # in record 4's length
    path.write_bytes(bytes(data))
    found = journal_mod.read(path)
    assert found.records == recs[:2] and found.good_bytes == starts[2] and found.lost == 2
    assert found.salvaged == [{"k": "lost", "b": len(frames[2])}, recs[3], {"k": "lost", "b": len(frames[4])}, recs[5]]
    path.write_bytes(bytes(data[: starts[5] + 7]))  # and a torn last record: nothing follows it
    assert journal_mod.read(path).salvaged == [{"k": "lost", "b": len(frames[2])}, recs[3]]


def _record_at(path: Path, kind: str, fraction: float) -> tuple[int, int]:
    """(byte offset, index) of the first record of ``kind`` past ``fraction`` of the journal."""
    data, pos, n, found = path.read_bytes(), 0, 0, None
    while pos < len(data):
        length = int.from_bytes(data[pos:pos + 4], "big")
        rec = journal_mod.msgpack.unpackb(data[pos + 8:pos + 8 + length], raw=False, strict_map_key=False)
        if found is None and rec.get("k") == kind and pos >= fraction * len(data):
            found = (pos, n)
        pos, n = pos + 8 + length, n + 1
    return found


def _flip(path: Path, at: int) -> bytes:
    data = bytearray(path.read_bytes())
    data[at + 12] ^= 0x40  # in the record's payload
    path.write_bytes(bytes(data))
    return bytes(data)


def test_a_flipped_byte_mid_journal_loses_only_the_record_it_touched(finished_run, tmp_path):
    """One flipped byte in the middle cut everything after it in place (1,053 of 2,130 results
    gone, said at INFO, no copy kept, the checkpoint that held them dropped). Now reading goes
    on at the next whole record: a damaged tournament is made again by the replay, a damaged
    result under a checkpoint is not needed, and every other record is kept; the damaged bytes
    are kept aside and the resume says at WARNING what it did."""
    before = journal_results(finished_run)
    for kind in ("tournament", "result"):
        run_dir = copy_run(finished_run, tmp_path / kind)
        path = run_dir / "journal.bin"
        at, index = _record_at(path, kind, 0.5)
        data = _flip(path, at)
        done = resume_to(run_dir, 400)
        assert done.returncode == 0, done.stderr[-2000:]
        warned = [line for line in done.stderr.splitlines() if " WARNING " in line]
        assert any("1 damaged record(s) passed over" in line for line in warned), done.stderr[-2000:]
        assert not any("checkpoint" in line and "holds" in line for line in warned), warned
        assert (run_dir / "journal.bin.damaged-1").read_bytes() == data[at:]
        after = journal_results(run_dir)
        lost = {} if kind == "tournament" else {journal_mod.read(finished_run / "journal.bin").records[index]["i"]}
        assert {i: f for i, f in before.items() if i not in lost}.items() <= after.items()
        assert "400 evaluations reached" in done.stdout and "Traceback" not in done.stderr


def test_a_flipped_result_with_no_checkpoint_over_it_is_made_again_from_the_next_results_copy(finished_run, tmp_path):
    """Each result record carries the one before it: a lost result that no checkpoint holds is made
    again from that copy, and the run replays whole. Two results lost in a row cannot be: the
    journal is cut at the first (the tail kept aside), as for a journal of an older evofarm."""
    before = journal_results(finished_run)
    for flips in (1, 2):
        run_dir = copy_run(finished_run, tmp_path / f"flips-{flips}")
        for f in run_dir.glob("checkpoint*"):
            f.unlink()
        path = run_dir / "journal.bin"
        at, index = _record_at(path, "result", 0.3)
        if flips == 2:
            _flip(path, _record_at(path, "result", (at + 1) / path.stat().st_size)[0])
        data = _flip(path, at)
        done = resume_to(run_dir, 400)
        assert done.returncode == 0, done.stderr[-2000:]
        warned = [line for line in done.stderr.splitlines() if " WARNING " in line]
        if flips == 1:
            assert any("1 damaged record(s) passed over (1 made again" in line for line in warned), done.stderr[-2000:]
            assert before.items() <= journal_results(run_dir).items()
        else:
            assert any(f"kept {index} good record(s)" in line and "do not replay" in line for line in warned), \
                done.stderr[-2000:]
        assert (run_dir / "journal.bin.damaged-1").read_bytes() == data[at:]
        assert "400 evaluations reached" in done.stdout and "Traceback" not in done.stderr


def test_a_deleted_or_emptied_journal_with_checkpoints_is_refused_not_restarted_at_zero(finished_run, tmp_path):
    for how in ("deleted", "emptied"):
        run_dir = copy_run(finished_run, tmp_path / how)
        if how == "deleted":
            (run_dir / "journal.bin").unlink()
        else:
            (run_dir / "journal.bin").write_bytes(b"")
        done = resume_to(run_dir, 400)
        assert done.returncode == 2, done.stderr[-2000:]
        assert f"journal.bin is {'missing' if how == 'deleted' else 'empty'}" in done.stderr
        assert "Traceback" not in done.stderr


def test_a_checkpoint_that_lacks_a_field_falls_back_to_an_older_one(finished_run, tmp_path):
    import gzip

    run_dir = copy_run(finished_run, tmp_path / "run")
    newest = run_dir / "checkpoint.json.gz"
    state = json.loads(gzip.decompress(newest.read_bytes()))
    del state["strategy"]["cells"]
    newest.write_bytes(gzip.compress(json.dumps(state).encode()))
    done = resume_to(run_dir, 400)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "checkpoint checkpoint.json.gz is damaged (KeyError" in done.stderr and "Traceback" not in done.stderr
    assert "400 evaluations reached" in done.stdout


def test_a_corrupt_newest_checkpoint_falls_back_and_the_run_goes_on(finished_run, tmp_path):
    run_dir = copy_run(finished_run, tmp_path / "run")
    (run_dir / "checkpoint.json.gz").write_bytes(b"\x1f\x8b" + os.urandom(100))
    done = resume_to(run_dir, 400)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "checkpoint checkpoint.json.gz is unreadable" in done.stderr
    assert "400 evaluations reached" in done.stdout


def test_a_checkpoint_that_cannot_be_written_is_reported_and_the_run_goes_on(finished_run, tmp_path):
    """The checkpoint's temporary file cannot be made (a directory holds its name): each
    checkpoint fails with one log line and an event, the run finishes, and the journal alone
    carries it to the next resume."""
    run_dir = copy_run(finished_run, tmp_path / "run")
    (run_dir / "checkpoint.json.gz.tmp").mkdir()
    done = resume_to(run_dir, 400)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "400 evaluations reached" in done.stdout
    assert "Traceback" not in done.stderr
    assert "not written: [Errno 21] Is a directory" in done.stderr
    assert "tournaments not written" in (run_dir / "events.log").read_text()
    assert len(journal_results(run_dir)) == 400
    (run_dir / "checkpoint.json.gz.tmp").rmdir()
    again = resume_to(run_dir, 450)
    assert again.returncode == 0 and "450 evaluations reached" in again.stdout, again.stderr[-2000:]
    assert RunStore(run_dir).checkpoints()[0][1]["strategy"]["evaluations"] == 450


def test_resume_rebuilds_exactly_what_the_journal_says(finished_run, tmp_path):
    run_dir = copy_run(finished_run, tmp_path / "run")
    resumed = resume_run(run_dir)
    resumed.journal.close()
    # the same run rebuilt from the seed and the whole journal, without any checkpoint
    exp = resumed.experiment
    scratch = fresh_strategy(exp)
    replay(scratch, journal_mod.read(run_dir / "journal.bin").records)
    a, b = resumed.scheduler.strategy, scratch
    assert a.tournaments == b.tournaments and a.evaluations == b.evaluations == 300
    assert [c.id for c in a.grid.cells] == [c.id for c in b.grid.cells]
    assert all(x.genome == y.genome and x.fitness == y.fitness for x, y in zip(a.grid.cells, b.grid.cells))
    assert a.rng.bit_generator.state == b.rng.bit_generator.state
    assert len(a.line.out) == 0 and len(a.line.waiting) == len(b.line.waiting)


def test_a_journal_with_genomes_as_float_lists_replays_the_same(finished_run):
    """Journals written before offspring genomes were bytes hold lists of floats: both read alike."""
    from evofarm.common.genome import unpack_values
    from evofarm.server.recovery import RecoveryError
    from evofarm.server.runner import load_run_experiment

    exp = load_run_experiment(RunStore(finished_run))
    records = journal_mod.read(finished_run / "journal.bin").records
    tournaments = [r for r in records if r.get("k") == "tournament"]
    assert tournaments and all(isinstance(o[3], bytes) for r in tournaments for o in r["offspring"])
    old = [dict(r, offspring=[[*o[:3], unpack_values(o[3]).tolist()] for o in r["offspring"]])
           if r.get("k") == "tournament" else r for r in records]
    a, b = fresh_strategy(exp), fresh_strategy(exp)
    replay(a, records)
    replay(b, old)
    assert a.tournaments == b.tournaments > 0
    assert all(x.genome == y.genome and x.fitness == y.fitness for x, y in zip(a.grid.cells, b.grid.cells))
    first = next(i for i, r in enumerate(old) if r.get("k") == "tournament")
    old[first]["offspring"][0][3][0] += 1e-9  # a journal that is not this run's is still caught
    with pytest.raises(RecoveryError, match="does not replay the same"):
        replay(fresh_strategy(exp), old)


def test_stop_conditions_count_across_resumes(finished_run, tmp_path):
    run_dir = copy_run(finished_run, tmp_path / "run")
    done = resume_to(run_dir, 300)  # already reached: the resumed run ends at once
    assert done.returncode == 0 and "300 evaluations reached" in done.stdout
    assert 'evaluations = 300' in (run_dir / "experiment.toml").read_text()


def test_ctrl_c_writes_a_final_checkpoint_and_exits_130(tmp_path):
    port, run_dir = free_port(), tmp_path / "run"
    srv = Proc(["run", "darwin-e16", "--workers", "1", "--listen", endpoint(port), "--run-dir", str(run_dir)],
               tmp_path, "run")
    srv.wait_for("joined", timeout=60)
    time.sleep(1.5)
    srv.signal(signal.SIGINT)
    assert srv.wait(60) == 130
    state = RunStore(run_dir).checkpoints()[0][1]
    results = journal_results(run_dir)
    assert state["strategy"]["evaluations"] == len(results) > 0


def test_a_run_killed_and_resumed_keeps_its_farm_name_unless_renamed(tmp_path, procs):
    """`evofarm server darwin-e16 --farm kills --run-dir R`, kill -9, `evofarm server R`: it comes
    back as farm `kills` (its fleet and dashboards know it by that name), not as R's folder name;
    `--farm` on resume still renames it."""
    port, run_dir = free_port(), tmp_path / "R"
    first = Proc(["server", "darwin-e16", "--farm", "kills", "--run-dir", str(run_dir), "--listen", endpoint(port)],
                 tmp_path, "first")
    procs.append(first)
    first.wait_for("run directory")
    first.kill()
    again = Proc(["server", str(run_dir), "--listen", endpoint(port)], tmp_path, "again")
    procs.append(again)
    again.wait_for("run directory")
    assert "farm kills:" in again.text(), again.text()[-2000:]
    again.kill()
    renamed = Proc(["server", str(run_dir), "--farm", "other", "--listen", endpoint(port)], tmp_path, "renamed")
    procs.append(renamed)
    renamed.wait_for("run directory")
    assert "farm other:" in renamed.text()
    renamed.kill()
    again = Proc(["server", str(run_dir), "--listen", endpoint(port)], tmp_path, "third")
    procs.append(again)
    again.wait_for("run directory")
    assert "farm other:" in again.text()  # the name it was last given


def test_a_run_directory_written_by_earlier_code_replays_bit_for_bit_and_resumes(tmp_path):
    """`tests/data/run-v5`: 60 evaluations of darwin-e16 (seed 11) written by the code of
    evaluation version 5; it must replay its best with the stored fitness, bit for bit, and
    resume, whatever the code around it becomes (and on whatever x86-64 CPU: the fixture was
    written on another machine than most that run this)."""
    run_dir = copy_run(Path(__file__).parent / "data" / "run-v5", tmp_path / "old")
    best = json.loads((run_dir / "best.json").read_text())
    replayed = run(["replay", str(run_dir), "--json"])
    assert replayed.returncode == 0, replayed.stderr[-2000:]
    summary = json.loads(replayed.stdout)
    assert summary["fitness"] == summary["stored_fitness"] == best["fitness"]
    assert summary["notes"] == []
    before = len(journal_results(run_dir))
    resumed = resume_to(run_dir, before + 20)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert len(journal_results(run_dir)) >= before + 20


def test_a_run_of_another_evaluation_version_says_so_on_replay_and_resumes(tmp_path):
    """`tests/data/run-v4` was evaluated by version 4 (the network's numbers then depended on
    the CPU): its replay names the version, and the run still goes on."""
    run_dir = copy_run(Path(__file__).parent / "data" / "run-v4", tmp_path / "old")
    replayed = run(["replay", str(run_dir), "--json"])
    assert replayed.returncode == 0, replayed.stderr[-2000:]
    assert "this run was evaluated with evaluation version 4; this evofarm's is 5" in json.loads(replayed.stdout)["notes"]
    before = len(journal_results(run_dir))
    resumed = resume_to(run_dir, before + 10)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert len(journal_results(run_dir)) >= before + 10


def test_a_run_starts_from_another_runs_last_population_and_keeps_it_when_that_run_is_gone(finished_run, tmp_path):
    """Incremental evolution: a second experiment (here F5 on E16's network) starts from the
    first run's last population, cell by cell; the run directory keeps those genomes, so it
    resumes and replays after the first run is gone; a run of another network is refused."""
    from evofarm.server.runner import read_run

    source = copy_run(finished_run, tmp_path / "stage-1")
    run_dir = tmp_path / "run"
    done = run(["run", "darwin-e16-f5", "--from", str(source), "--workers", "2", "--max-evaluations", "70",
                "--listen", endpoint(free_port()), "--run-dir", str(run_dir), "--seed", "3"])
    assert done.returncode == 0, done.stderr[-2000:]
    assert f'init_run = "{source}"' in (run_dir / "experiment.toml").read_text()
    last = read_run(source).strategy.cells()
    second = read_run(run_dir)
    assert [g.values.tolist() for g in second.first] == [c.genome.values.tolist() for c in last]
    exported = run(["export", str(run_dir), "--id", "0"])
    assert exported.returncode == 0, exported.stderr[-2000:]
    assert json.loads(exported.stdout)["genome"]["values"] == last[0].genome.values.tolist()
    for f in source.iterdir():
        f.unlink()
    source.rmdir()
    again = resume_to(run_dir, 90)
    assert again.returncode == 0 and "90 evaluations reached" in again.stdout, again.stderr[-2000:]
    other = tmp_path / "other.toml"
    other.write_text(f'preset = "darwin-e17"\n[evolution]\ninit = "run"\ninit_run = "{run_dir}"\n')
    refused = run(["run", str(other), "--workers", "1", "--run-dir", str(tmp_path / "r3"), "--listen",
                   endpoint(free_port())])
    assert refused.returncode == 2 and "evolution.init_run" in refused.stderr and "Traceback" not in refused.stderr
    assert not (tmp_path / "r3").exists()


def test_a_second_server_on_a_run_directory_is_refused_and_a_killed_ones_lock_dies_with_it(procs, tmp_path):
    """Two servers on one directory both ran and both appended to the journal, and the run could
    never be resumed again. Now the second is refused with a line that names the first's process;
    a server killed with -9 leaves no lock behind."""
    from .farm_helpers import Proc, endpoint, free_port, server

    port = free_port()
    first = server(procs, tmp_path, "darwin-e16", "locked", port)
    run_dir = tmp_path / "locked"
    before = (run_dir / "journal.bin").read_bytes()
    second = Proc(["server", str(run_dir), "--listen", endpoint(free_port())], tmp_path, "second")
    procs.append(second)
    assert second.wait(60) == 2
    assert f"no other server is running on (process {first.pid} is)" in second.text()
    assert "Traceback" not in second.text()
    assert (run_dir / "journal.bin").read_bytes() == before, "the second server touched nothing"
    assert first.proc.poll() is None
    first.kill()
    again = Proc(["server", str(run_dir), "--listen", endpoint(free_port()), "--max-evaluations", "1"], tmp_path, "again")
    procs.append(again)
    again.wait_for("resumed", 60)


def test_a_server_killed_before_its_first_560_tournaments_still_leaves_a_checkpoint(procs, tmp_path):
    """Checkpoints came every 560 tournaments only: a server whose every life was shorter never
    wrote one, and each resume replayed the whole journal. Now one is written at least every
    farm.checkpoint_s while the run makes steps."""
    from .farm_helpers import SLOW, experiment_file, server, workers

    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5) + "    checkpoint_s = 2.0\n")
    srv = server(procs, tmp_path, exp, "often", port)
    workers(procs, tmp_path, port, 1)
    run_dir = tmp_path / "often"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (run_dir / "checkpoint.json.gz").exists():
        time.sleep(0.2)
    srv.kill()
    state = RunStore(run_dir).checkpoints()[0][1]
    assert 0 < state["strategy"]["steps"] < 560


def test_a_journal_shorter_than_the_newest_checkpoint_loses_nothing_the_checkpoint_holds(finished_run, tmp_path):
    """A journal that lost its tail (cut at a record's end) against a checkpoint that holds more:
    the checkpoint was passed over for an older one, or for the journal from the start, and what
    only it held was lost. Now the checkpoint wins, the journal is padded with `lost` records to
    its count, and a second resume finds the run whole."""
    import gzip

    run_dir = copy_run(finished_run, tmp_path / "run")
    path = run_dir / "journal.bin"
    held = json.loads(gzip.decompress((run_dir / "checkpoint.json.gz").read_bytes()))["journal_records"]
    at, index = _record_at(path, "result", 0.6)
    path.write_bytes(path.read_bytes()[:at])
    done = resume_to(run_dir, 400)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"holds {held} journal records, the journal {index}: the checkpoint wins" in done.stderr, done.stderr[-2000:]
    records = journal_mod.read(path).records
    assert [r["k"] for r in records[index:held]] == ["lost"] * (held - index)
    again = resume_to(run_dir, 450)
    assert again.returncode == 0 and "450 evaluations reached" in again.stdout, again.stderr[-2000:]
    assert "the checkpoint wins" not in again.stderr


def test_throughput_reads_wall_times_and_leaves_out_a_torn_line_and_an_old_files_rows(tmp_path):
    """`evofarm plot`'s evaluations per second come from stats.csv's wall times."""
    (tmp_path / "stats.csv").write_text(
        "steps,evaluations,max_fitness,mean_fitness,wall_time_s\n"
        "56,112,1.0,0.5,10.000\n112,212,2.0,0.7,20.000\n168,512,2.5,0.9,30.000\n224,6")
    store = RunStore(tmp_path)
    assert [r.steps for r in store.stats.rows()] == [56, 112, 168]
    assert store.stats.throughput() == [(20.0, 10.0), (30.0, 30.0)]
    (tmp_path / "stats.csv").write_text("tournaments,evaluations,max_fitness,mean_fitness\n56,112,1.0,0.5\n")
    assert len(store.stats.rows()) == 1 and store.stats.throughput() == []

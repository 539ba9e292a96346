"""The farm with real processes on loopback: a server, workers, a router, and what goes wrong."""

from __future__ import annotations

import csv
import json
import logging
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import msgpack
import pytest

from evofarm.common import versions, wire
from evofarm.server import journal
from evofarm.server.status_view import farm_status

from .farm_helpers import EVOFARM, SLOW, Probe, Proc, Sitter, children, endpoint, experiment_file, free_port, server, workers

pytestmark = pytest.mark.farm


def test_run_finishes_by_itself_and_leaves_progress_rows(tmp_path):
    port = free_port()
    run_dir = tmp_path / "r"
    done = subprocess.run(
        [EVOFARM, "run", "darwin-e16", "--workers", "2", "--max-evaluations", "150", "--listen", endpoint(port),
         "--run-dir", str(run_dir)], capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "150 evaluations reached" in done.stdout
    rows = list(csv.DictReader(open(run_dir / "stats.csv")))
    assert rows and int(rows[0]["steps"]) == 56
    assert float(rows[0]["max_fitness"]) >= float(rows[0]["mean_fitness"])
    best = json.loads((run_dir / "best.json").read_text())
    assert best["fitness"] is not None and len(best["genome"]["values"]) == 385
    assert "Traceback" not in done.stderr
    # No more tasks out than the stop still needs: none evaluated in vain after the end.
    assert "came after" not in done.stderr, done.stderr[-3000:]
    applied = [r for r in journal.read(run_dir / "journal.bin").records if r.get("k") == "result"]
    assert len(applied) == 150


def test_progress_lines_give_rates_of_this_session():
    """On a terminal a line comes every second; the last one (the run's end, Ctrl-C) may follow
    one at once, with no result between: it read "eval/s 0.0" every time. The first one of a
    resumed run read its earlier evaluations as made in no time (2,341/s)."""
    import io

    from evofarm.robots import load
    from evofarm.farm_commands import Progress
    from evofarm.server.runner import _scheduler, fresh_strategy

    exp = load("darwin-e16")
    sched = _scheduler(exp, fresh_strategy(exp), None)
    for _ in range(30):  # as a resumed run, with evaluations done before this session
        sched.strategy.tell(sched.strategy.ask().id, 1.0)
    out = io.StringIO()
    progress = Progress(out)
    progress.tty = True

    def status():
        return farm_status(sched, time.monotonic(), "f", "darwin-e16")

    progress.tick(status)
    for _ in range(20):
        sched.strategy.tell(sched.strategy.ask().id, 1.0)
    time.sleep(1.05)
    progress.tick(status)  # a line, as every second
    progress.tick(status, force=True)  # the last one, at once
    rates = [float(m) for m in re.findall(r"eval/s (\S+)", out.getvalue())]
    assert len(rates) == 3 and rates[0] == 0.0
    assert 0 < rates[1] <= 20 / 1.05 + 0.1 and 0 < rates[2] <= 20 / 1.05 + 0.1, rates  # 20 results in >= 1.05 s


@pytest.mark.serial
def test_status_json_of_a_live_run(procs, tmp_path):
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=20))
    srv = server(procs, tmp_path, exp, "live", port, "--max-evaluations", "5000")
    workers(procs, tmp_path, port, 1)
    probe = Probe(port)
    try:
        # A first pong too: an evaluation can end before the first ping round (0.5 s) has come.
        probe.wait_status("live", lambda s: s["evaluations"] >= 1 and s["in_flight"] >= 1 and s["workers"]
                          and all(w["last_pong_s"] is not None for w in s["workers"]), what="an evaluation and a pong")
    finally:
        probe.close()
    done = subprocess.run([EVOFARM, "status", "--json", "--connect", endpoint(port)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    status = json.loads(done.stdout)
    for key in ("farm", "experiment", "evaluations", "tournaments", "pending", "in_flight", "workers", "best", "grid"):
        assert key in status
    assert status["farm"] == "live"
    assert len(status["grid"]) == 7 and all(len(row) == 8 for row in status["grid"])
    (w,) = status["workers"]
    assert {"id", "host", "state", "last_pong_s", "evaluations"} <= set(w)
    assert w["state"] == "evaluating" and w["last_pong_s"] is not None and w["last_pong_s"] < 2.0
    human = subprocess.run([EVOFARM, "status", "--connect", endpoint(port)], capture_output=True, text=True, timeout=60)
    assert "farm live" in human.stdout and w["id"] in human.stdout
    assert re.search(r"best -?\d+\.\d{4} \(id \d+\)", human.stdout), human.stdout  # not 17 digits
    assert re.search(r"last pong \d+\.\d s", human.stdout), human.stdout
    srv.signal(signal.SIGINT)
    assert srv.wait(30) == 130


def _evaluating_child(probe, farm, spawner):
    """Waits until a child of `spawner` that has returned a result (a worker's first loss of an
    individual is free until then) holds a lease; returns (worker id, child pid)."""
    def busy(w):
        return w["state"] == "evaluating" and w["evaluations"] > 0 and w["id"].split("-")[-2] == str(spawner.pid)
    status = probe.wait_status(farm, lambda s: any(busy(w) for w in s["workers"]), what="a busy, proven worker")
    wid = next(w["id"] for w in status["workers"] if busy(w))
    (child,) = children(spawner.pid)
    return wid, child


def _lost_and_evaluated_again(events: str, wid: str, why: str = ".*") -> None:
    """The events log says `wid` was lost (why: a pattern), and its individual was evaluated
    after that one lost attempt."""
    lost = re.search(rf"worker {re.escape(wid)} lost {why}; individual (\d+) requeued", events)
    assert lost, events
    assert re.search(rf"individual {lost.group(1)} evaluated by \S+ after 1 lost or failed attempt", events), events


def _farm_with_a_victim(procs, tmp_path, farm, pong_timeout, evaluations):
    """A server on full-length evaluations and two one-process worker fleets, one to be harmed."""
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=pong_timeout))
    srv = server(procs, tmp_path, exp, farm, port, "--max-evaluations", str(evaluations))
    victim = workers(procs, tmp_path, port, 1, name="victim")
    workers(procs, tmp_path, port, 1, name="other")
    return srv, victim, Probe(port)


@pytest.mark.serial
def test_killed_worker_is_lost_and_its_individual_evaluated_by_another(procs, tmp_path):
    srv, victim, probe = _farm_with_a_victim(procs, tmp_path, "kill", pong_timeout=5, evaluations=20)
    try:
        wid, child = _evaluating_child(probe, "kill", victim)
        t0 = time.monotonic()
        os.kill(child, signal.SIGKILL)
        status = probe.wait_status("kill", lambda s: s["counters"].get("lost_leases", 0) >= 1, timeout=6,
                                   what="the lost lease")
        assert time.monotonic() - t0 < 5.0, "lost within the ping timeout"
        # Shown lost: in the events status carries (the dashboard's). Its state alone may read
        # "evaluating" again by now: the spawner restarts the slot under the same id at once.
        assert any(text.startswith(f"worker {wid} lost") for _, _, text in status["events"]), status["events"]
    finally:
        probe.close()
    assert srv.wait(120) == 0
    _lost_and_evaluated_again((tmp_path / "kill" / "events.log").read_text(), wid)
    assert "restarting" in victim.text(), "the spawner restarts the killed process"


def test_a_killed_worker_holding_a_batch_loses_none_of_it(procs, tmp_path):
    """darwin-e16's early evaluations are short: a worker holds several tasks at once. Killed,
    every one of them is requeued and evaluated by the other worker; the run finishes."""
    port = free_port()
    srv = server(procs, tmp_path, "darwin-e16", "batchkill", port, "--max-evaluations", "600")
    victim = workers(procs, tmp_path, port, 1, name="victim")
    workers(procs, tmp_path, port, 1, name="other")
    probe = Probe(port)
    try:
        probe.wait_status("batchkill", lambda s: s["evaluations"] >= 100 and s["in_flight"] >= 4, timeout=60,
                          what="several tasks out")
        (child,) = children(victim.pid)
        os.kill(child, signal.SIGKILL)
        probe.wait_status("batchkill", lambda s: s["counters"].get("lost_leases", 0) >= 2, timeout=10,
                          what="the victim's leases revoked")
    finally:
        probe.close()
    assert srv.wait(120) == 0
    events = (tmp_path / "batchkill" / "events.log").read_text()
    lost = re.findall(r"worker \S+ lost \(its session closed\); individual (\d+) requeued", events)
    assert len(lost) >= 2, events[-3000:]  # more than the one it was evaluating
    for ind in lost:
        assert re.search(rf"individual {ind} evaluated by \S+ after 1 lost or failed attempt", events), ind
    records = journal.read(tmp_path / "batchkill" / "journal.bin").records
    applied = [r["i"] for r in records if r.get("k") == "result"]
    assert len(applied) == len(set(applied)) == 600  # each counted once


@pytest.mark.serial
def test_hung_worker_is_lost_after_the_pong_timeout(procs, tmp_path):
    # 30 evaluations: the other worker alone must not reach the stop condition before the
    # pong timeout (with 10, ~0.35 s each, it did in ~3 s: the run ended before the loss).
    srv, victim, probe = _farm_with_a_victim(procs, tmp_path, "hung", pong_timeout=3, evaluations=30)
    try:
        wid, child = _evaluating_child(probe, "hung", victim)
        os.kill(child, signal.SIGSTOP)  # what a network cut or a stuck simulator looks like
        t0 = time.monotonic()
        probe.wait_status("hung", lambda s: s["counters"].get("lost_leases", 0) >= 1, timeout=10, what="the lost lease")
        # The last pong came up to a ping interval (0.5 s) and its latency before the stop.
        assert 2.0 < time.monotonic() - t0 < 6.0
        os.kill(child, signal.SIGCONT)
    finally:
        probe.close()
    assert srv.wait(120) == 0
    assert "no pong for" in (tmp_path / "hung" / "events.log").read_text()


def test_a_server_stopped_longer_than_the_pong_timeout_revokes_nothing_when_woken(procs, tmp_path):
    """A server stopped (SIGSTOP, a swapped-out VM, a debugger) for longer than the pong timeout:
    when it runs again its workers' pongs and reports are queued unread, and the time it slept is
    not theirs. It revokes no lease for that time, and every result queued is kept."""
    srv, victim, probe = _farm_with_a_victim(procs, tmp_path, "sleeper", pong_timeout=2, evaluations=40)
    try:
        _evaluating_child(probe, "sleeper", victim)
        os.killpg(srv.pid, signal.SIGSTOP)
        time.sleep(5)
        os.killpg(srv.pid, signal.SIGCONT)
        status = probe.wait_status("sleeper", lambda s: s["counters"].get("server_stalls", 0) >= 1, timeout=10,
                                   what="the stall seen")
        assert status["counters"].get("lost_leases", 0) == 0, status["counters"]
    finally:
        probe.close()
    assert srv.wait(120) == 0
    events = (tmp_path / "sleeper" / "events.log").read_text()
    assert "no pong for" not in events and "did not run for" in events, events[-3000:]


@pytest.mark.serial
def test_a_stuck_evaluation_gets_its_process_killed_and_restarted(procs, tmp_path):
    """A simulation stuck in PyBullet's C code holds the GIL: the process cannot help itself and
    stops answering pings, and a spawner that only watched for deaths would keep it for good.
    Here the process is stopped (SIGSTOP) in an evaluation; its spawner kills it after
    --stuck-timeout and starts it again, the server requeues its task at once (the session
    closed), long before the pong timeout (120 s here), and the run finishes. A whole fleet
    stopped and resumed (Ctrl-Z, fg) is not stuck."""
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=120))
    # 80: the other worker goes on while the fleet is stopped (~6 s, ~0.35 s an evaluation), and
    # every task the victim held must still be evaluated again before the end (with 40, one was not).
    srv = server(procs, tmp_path, exp, "stuck", port, "--max-evaluations", "80")
    victim = workers(procs, tmp_path, port, 1, "--stuck-timeout", "2", name="victim")
    workers(procs, tmp_path, port, 1, name="other")
    probe = Probe(port)
    try:
        wid, child = _evaluating_child(probe, "stuck", victim)
        os.killpg(victim.pid, signal.SIGSTOP)  # the spawner with its child, longer than the timeout
        time.sleep(3)
        os.killpg(victim.pid, signal.SIGCONT)
        time.sleep(1.5)
        assert "a stuck simulation" not in victim.text() and children(victim.pid) == [child]
        for attempt in range(3):  # a stop that lands between two evaluations (~1 ms of ~350) is not one in an evaluation
            os.kill(child, signal.SIGSTOP)
            t0 = time.monotonic()
            try:
                victim.wait_for("a stuck simulation", timeout=6)
                break
            except AssertionError:
                os.kill(child, signal.SIGCONT)
                time.sleep(0.1)
        else:
            raise AssertionError(f"a stopped worker was never killed:\n{victim.text()[-3000:]}")
        assert 2.0 <= time.monotonic() - t0 < 5.0
        assert not Path(f"/proc/{child}").exists(), "killed and reaped"
        probe.wait_status("stuck", lambda s: s["counters"].get("lost_leases", 0) >= 1, timeout=5,
                          what="the stuck worker's lease revoked")
        probe.wait_status("stuck", lambda s: any(w["id"] == wid and w["evaluations"] > 0 and w["state"] == "evaluating"
                                                 for w in s["workers"]) and children(victim.pid) != [child],
                          timeout=30, what="the restarted process at work")
    finally:
        probe.close()
    assert srv.wait(120) == 0
    events = (tmp_path / "stuck" / "events.log").read_text()
    _lost_and_evaluated_again(events, wid, r"\(its session closed\)")
    assert f"worker {wid} is back" in events
    assert "restarting it (restart 1)" in victim.text()


def test_workers_carry_on_after_a_router_restart(procs, tmp_path):
    port = free_port()
    router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
    procs.append(router)
    router.wait_for("router listening")
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=20))
    srv = server(procs, tmp_path, exp, "rr", port, "--max-evaluations", "14", connect=True)
    workers(procs, tmp_path, port, 2)
    probe = Probe(port)
    try:
        before = probe.wait_status("rr", lambda s: s["evaluations"] >= 3, what="3 evaluations")
        router.kill()
        time.sleep(1.0)
        router2 = Proc(["router", "--listen", endpoint(port)], tmp_path, "router2")
        procs.append(router2)
        router2.wait_for("router listening")
        probe.wait_status("rr", lambda s: s["evaluations"] > before["evaluations"] + 2, timeout=60,
                          what="evaluations after the restart")
    finally:
        probe.close()
    assert srv.wait(120) == 0


def test_workers_started_before_their_router_are_restarted_and_then_connect(procs, tmp_path, caplog):
    """A worker process that has not registered in time is restarted (the seed's hung Webots);
    the usual cause is a router not up yet, which the log line names."""
    from evofarm.worker.spawner import Spawner

    port = free_port()
    caplog.set_level(logging.INFO, logger="evofarm.worker")
    spawner = Spawner({"connect": [endpoint(port)]}, 1, register_timeout_s=3.0)
    spawner.start()

    def watch(done, seconds):
        deadline = time.monotonic() + seconds
        while not done() and time.monotonic() < deadline:
            spawner.check()
            time.sleep(0.2)
        return done()

    try:
        assert watch(lambda: spawner.restarts >= 1, 30), "no restart of a worker that could not register"
        assert f"did not register within 3 s (is a router reachable at {endpoint(port)}?)" in caplog.text
        router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
        procs.append(router)
        router.wait_for("router listening")
        assert watch(lambda: all(s.registered.is_set() for s in spawner.slots), 30), "not registered with the router up"
        restarts = spawner.restarts
        watch(lambda: False, 4.0)  # registered: left alone
        assert spawner.restarts == restarts and spawner.any_alive()
    finally:
        spawner.stop()


@pytest.mark.serial
def test_a_fleet_waiting_for_its_router_says_so_and_stops_at_once(procs, tmp_path):
    port = free_port()
    fleet = Proc(["worker", "--procs", "2", "--connect", endpoint(port)], tmp_path, "fleet")
    procs.append(fleet)
    fleet.wait_for(f"no worker process has reached a router yet: waiting for one at {endpoint(port)}")
    assert fleet.text().count("waiting for") == 1, "said once for the fleet, not per process"
    t0 = time.monotonic()
    fleet.signal(signal.SIGTERM)
    assert fleet.wait(30) == 0
    assert time.monotonic() - t0 < 5.0, "a stop waited for the children's kill timeout"


@pytest.mark.serial
def test_a_server_waiting_for_its_router_says_so_stops_at_once_or_goes_on_when_it_comes(procs, tmp_path):
    port = free_port()
    waiting = Proc(["server", "darwin-e16", "--connect", endpoint(port), "--run-dir", str(tmp_path / "never")],
                   tmp_path, "waiting")
    procs.append(waiting)
    waiting.wait_for(f"server: waiting for a router at {endpoint(port)} (Ctrl-C stops)")
    t0 = time.monotonic()
    waiting.signal(signal.SIGTERM)
    assert waiting.wait(30) == -signal.SIGTERM and time.monotonic() - t0 < 5.0
    assert not (tmp_path / "never").exists()
    srv = Proc(["server", "darwin-e16", "--farm", "late", "--run-dir", str(tmp_path / "late"), "--connect",
                endpoint(port), "--max-evaluations", "20"], tmp_path, "late")
    procs.append(srv)
    srv.wait_for("waiting for a router")
    router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
    procs.append(router)
    router.wait_for("router listening")
    workers(procs, tmp_path, port, 1, "--farm", "late", "--once")
    assert srv.wait(120) == 0, srv.text()[-2000:]


V = wire.PROTOCOL
RESULT = {"task_id": 1, "lease": "y", "outcome": "result", "fitness": 1.0}
HOSTILE = [
    b"", b"\x00", b"\xff" * 64, os.urandom(300), b"garbage" * 1000,
    msgpack.packb([1, 2, 3]), msgpack.packb("text"), msgpack.packb(None),
    msgpack.packb({"v": 99, "type": "get_task", "worker": "x", "host": "h"}),
    msgpack.packb({"v": V, "type": "get_task"}),
    msgpack.packb({"v": V, "type": "get_task", "worker": 5, "host": "h"}),
    msgpack.packb({"v": V, "type": "get_task", "worker": "x", "host": "h", "extra": 1}),
    msgpack.packb({"v": V, "type": "get_task", "worker": "x", "host": "h", "count": 0}),
    msgpack.packb({"v": V, "type": "get_task", "worker": "x", "host": "h", "count": 10**6}),
    msgpack.packb({"v": V, "type": "nonsense"}),
    msgpack.packb({"v": V, "type": "report", "worker": "x", "host": "h", "results": [dict(RESULT, fitness=float("nan"))]}),
    msgpack.packb({"v": V, "type": "report", "worker": "x", "host": "h", "results": [dict(RESULT, outcome="explode")]}),
    msgpack.packb({"v": V, "type": "report", "worker": "x", "host": "h", "results": [RESULT, "not a map"]}),
    msgpack.packb({"v": V, "type": "report", "worker": "x", "host": "h", "results": [dict(RESULT, extra=1)]}),
    msgpack.packb({"v": V, "type": "report", "worker": "x", "host": "h", "results": [RESULT] * 65}),
    msgpack.packb({"v": V, "type": "report", "worker": "x", "host": "h", "results": RESULT}),
    msgpack.packb({"v": V, "type": "report", "worker": "x", "host": "h", "results": [RESULT], "next": -1}),
    msgpack.packb({"v": 1, "type": "report", "worker": "x", "host": "h", "task_id": 1, "lease": "y",
                   "outcome": "result", "fitness": 1.0}),  # protocol 1's single report
    msgpack.packb({"v": V, "type": "get_experiment", "hash": "nope"}),
    msgpack.packb({"v": V, "type": "get_task", "worker": "x" * 70_000, "host": "h"}),
    msgpack.packb({1: 2}),
    msgpack.packb(msgpack.ExtType(5, b"boom")),
    msgpack.packb({"v": V, "type": "pong", "worker": "w", "host": "h", "frame": "x"}),
]


def test_hostile_bytes_on_every_key_change_nothing(procs, tmp_path):
    port = free_port()
    srv = server(procs, tmp_path, "darwin-e16", "hostile", port, "--max-evaluations", "120")
    probe = Probe(port)
    try:
        before = probe.status("hostile")
        for key in ("task", "result", "experiment", "status", "ping/x", "alive/x", "server", "nothing"):
            for payload in HOSTILE:
                probe.raw_get(f"evofarm/hostile/{key}", payload, timeout=1.0)
                probe.session.put(f"evofarm/hostile/{key}", payload)
        # a well-formed report with a forged lease token
        forged = wire.encode("report", worker="intruder", host="h",
                             results=[{"task_id": 1, "lease": "0" * 16, "outcome": "result", "fitness": 1e9}])
        probe.raw_get("evofarm/hostile/result", forged)
        after = probe.status("hostile")
        for key in ("evaluations", "tournaments", "pending", "in_flight", "grid", "best"):
            assert after[key] == before[key], key
        assert after["counters"]["invalid_messages"] >= 3 * (len(HOSTILE) - 5)
        workers(procs, tmp_path, port, 2)
    finally:
        probe.close()
    assert srv.wait(120) == 0
    assert "Traceback" not in srv.text()
    assert "invalid task message ignored" in srv.text()


def test_reports_carry_batches_of_results_and_ask_for_more(procs, tmp_path):
    port = free_port()
    srv = server(procs, tmp_path, "darwin-e16", "batch", port, "--max-evaluations", "150")
    probe = Probe(port)

    def ask(kind, **fields):
        return probe.ask("batch", kind, "p", **fields)

    def result(task, fitness, lease=None):
        return {"task_id": task["task_id"], "lease": lease or task["lease"], "outcome": "result", "fitness": fitness}

    try:
        (got,) = ask("get_task", count=3, wait_s=0.0)
        assert got["type"] == "none", "no lease for a worker without its liveliness token"
        probe.register("batch", "p")
        (got,) = ask("get_task", count=3, wait_s=0.0)
        assert got["type"] == "tasks" and len(got["tasks"]) == 3
        assert got["hold"] == 56 // 3  # the one worker's share of a third of the grid
        assert len({t["individual"] for t in got["tasks"]}) == 3
        t0, t1, t2 = got["tasks"]
        assert probe.status("batch")["in_flight"] == 3
        # One forged result in a batch: the others count, the forged one does not, and no work comes back.
        replies = ask("report", next=2, results=[result(t0, 1.0), result(t1, 2.0), result(t2, 9e9, lease="0" * 16)])
        assert [r["type"] for r in replies] == ["ack"]
        assert [a["status"] for a in replies[0]["acks"]] == ["applied", "applied", "forged"]
        status = probe.status("batch")
        assert status["evaluations"] == 2 and status["in_flight"] == 1 and status["best"]["fitness"] == 2.0
        assert status["counters"]["forged_results"] == 1 and status["counters"]["reports"] == 1
        replies = ask("report", next=2, results=[result(t2, 0.5)])
        assert [r["type"] for r in replies] == ["tasks", "ack"] and len(replies[0]["tasks"]) == 2
        assert replies[1]["acks"] == [{"task_id": t2["task_id"], "status": "applied"}]
        # No worker gets more than its share, whatever it asks for.
        (more,) = ask("get_task", count=wire.MAX_BATCH, wait_s=0.0)
        assert len(more["tasks"]) == more["hold"] - 2  # it holds two already
        assert [r["type"] for r in ask("get_task", count=1, wait_s=0.0)] == ["none"]
        for kind, fields, field in (("get_task", {"count": wire.MAX_BATCH + 1}, "get_task.count"),
                                    ("get_task", {"count": 0}, "get_task.count"),
                                    ("report", {"next": -1, "results": []}, "report.next")):
            (err,) = ask(kind, **fields)
            assert err["type"] == "error" and field in err["error"]
        # A real worker on darwin-e16's short early evaluations sends several results per report.
        workers(procs, tmp_path, port, 1)
        status = probe.wait_status("batch", lambda s: s["evaluations"] >= 100, timeout=60, what="100 evaluations")
        assert status["counters"]["reports"] < status["counters"]["results"] / 2
    finally:
        probe.close()
    assert srv.wait(60) == 0


def test_checkpoints_come_at_most_every_few_seconds_however_fast_results_come(procs, tmp_path):
    """With no-op evaluations 560 tournaments take well under a second; a checkpoint (~35 ms on
    the server's one thread) then waits for checkpoint_min_s (5 s) since the last one."""
    port = free_port()
    srv = server(procs, tmp_path, "darwin-e16", "fast", port, "--max-evaluations", "12000")
    started = time.monotonic()
    fast = subprocess.Popen(
        [str(Path(EVOFARM).with_name("python")), "-m", "tests.benchmarks.bench_farm", "synthetic-worker",
         "--eval-ms", "0", "--connect", endpoint(port), "--farm", "fast"],
        cwd=Path(__file__).resolve().parents[1], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        assert srv.wait(120) == 0
        wall = time.monotonic() - started
    finally:
        os.killpg(fast.pid, signal.SIGTERM)
        fast.wait(30)
    events = (tmp_path / "fast" / "events.log").read_text()
    written = re.findall(r"checkpoint written at (\d+) tournaments", events)
    assert written and int(written[-1]) >= 5000  # the run itself: ~6,000 tournaments (10 intervals of 560)
    assert len(written) <= 2 + wall / 5.0, (len(written), wall)


def test_a_genome_that_breaks_the_simulation_is_retried_then_marked_failed(procs, tmp_path):
    port = free_port()
    # Time constants of 1e-300 make the Euler step overflow within 3 frames: every evaluation raises.
    exp = experiment_file(tmp_path, "boom", """
        preset = "darwin-e16"
        [controller]
        tau = [1e-300, 2e-300]
    """)
    srv = server(procs, tmp_path, exp, "boom", port, "--max-evaluations", "6")
    # Paused until both workers have asked: a retry goes to another worker only if the server
    # knows one (a worker that joins after the failures would find them all made on the first).
    control = [EVOFARM, "control", "--connect", endpoint(port), "--farm", "boom", "--run-dir", str(tmp_path / "boom")]
    assert subprocess.run([*control, "pause"], capture_output=True, timeout=30).returncode == 0
    workers(procs, tmp_path, port, 2)
    probe = Probe(port)
    try:
        probe.wait_status("boom", lambda s: len(s["workers"]) == 2, timeout=30, what="both workers asking")
    finally:
        probe.close()
    assert subprocess.run([*control, "resume"], capture_output=True, timeout=30).returncode == 0
    assert srv.wait(120) == 0
    events = (tmp_path / "boom" / "events.log").read_text()
    failed = re.findall(r"individual (\d+) marked failed after 3 attempts", events)
    assert len(failed) >= 6
    ind = failed[0]
    tried_on = set(re.findall(rf"evaluation of individual {ind} failed on (\S+): SimulationError", events))
    assert len(tried_on) == 2, "retried on the other worker where possible"


def test_two_farms_on_one_router_served_by_one_fleet(procs, tmp_path):
    port = free_port()
    router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
    procs.append(router)
    router.wait_for("router listening")
    a = server(procs, tmp_path, "darwin-e16", "farm-a", port, "--max-evaluations", "100", connect=True, name="a")
    b = server(procs, tmp_path, "darwin-e7", "farm-b", port, "--max-evaluations", "300", connect=True, name="b")
    # Both farms paused until both workers ask each: on a loaded machine one worker could
    # otherwise drain farm-a's 100 evaluations before the other has found it.
    controls = {farm: [EVOFARM, "control", "--connect", endpoint(port), "--farm", farm, "--run-dir", str(tmp_path / farm)]
                for farm in ("farm-a", "farm-b")}
    for control in controls.values():
        assert subprocess.run([*control, "pause"], capture_output=True, timeout=30).returncode == 0
    fleet = workers(procs, tmp_path, port, 2, "--once")
    probe = Probe(port)
    try:
        for farm in controls:
            probe.wait_status(farm, lambda s: len(s["workers"]) == 2, timeout=60, what=f"both workers asking {farm}")
    finally:
        probe.close()
    for control in controls.values():
        assert subprocess.run([*control, "resume"], capture_output=True, timeout=30).returncode == 0
    assert a.wait(120) == 0 and b.wait(120) == 0
    assert fleet.wait(60) == 0, fleet.text()[-2000:]
    for farm, n in (("farm-a", 100), ("farm-b", 300)):
        events = (tmp_path / farm / "events.log").read_text()
        assert f"{n} evaluations reached" in events
        assert len(set(re.findall(r"worker (\S+) joined", events))) == 2, "the same two workers served both"


def test_one_worker_serves_two_busy_farms_in_turn(procs, tmp_path):
    port = free_port()
    router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
    procs.append(router)
    router.wait_for("router listening")
    for farm in ("turn-a", "turn-b"):
        server(procs, tmp_path, "darwin-e16", farm, port, "--max-evaluations", "100000", connect=True, name=farm)
    workers(procs, tmp_path, port, 1)
    probe = Probe(port)
    try:
        # Both keep getting work: neither waits for the other to finish (they never would here).
        for farm in ("turn-a", "turn-b"):
            probe.wait_status(farm, lambda s: s["evaluations"] >= 40, timeout=60, what="40 evaluations")
        a, b = (probe.status(f)["evaluations"] for f in ("turn-a", "turn-b"))
        later = {f: probe.wait_status(f, lambda s, n=n: s["evaluations"] >= n + 20, timeout=30, what="more evaluations")
                 for f, n in (("turn-a", a), ("turn-b", b))}
        assert all(st["finished"] is None for st in later.values())
    finally:
        probe.close()


def test_a_busy_fleet_picks_up_a_farm_that_starts_later_and_drops_one_that_vanishes(procs, tmp_path):
    """A fleet serving one farm with work never looked for others: a farm started 5 s after it
    got no worker in 65 s. Farms come and go by their servers' liveliness tokens now: the new one
    is served within seconds, and one that goes (killed) is no longer asked."""
    port = free_port()
    router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
    procs.append(router)
    router.wait_for("router listening")
    first = server(procs, tmp_path, "darwin-e16", "early", port, "--max-evaluations", "100000", connect=True, name="early")
    fleet = workers(procs, tmp_path, port, 1)
    probe = Probe(port)
    try:
        probe.wait_status("early", lambda s: s["evaluations"] >= 20, timeout=60, what="the first farm served")
        time.sleep(5.0)
        server(procs, tmp_path, "darwin-e16", "late", port, "--max-evaluations", "100000", connect=True, name="late")
        probe.wait_status("late", lambda s: s["evaluations"] >= 10, timeout=20, what="the late farm served")
        first.kill()
        time.sleep(1.0)
        served = probe.status("late")["evaluations"]
        probe.wait_status("late", lambda s: s["evaluations"] >= served + 100, timeout=30, what="the late farm alone")
    finally:
        probe.close()
    assert "Traceback" not in fleet.text()


@pytest.mark.serial
def test_a_fleet_serves_on_within_seconds_of_a_farms_death_and_past_a_farm_that_never_answers(procs, tmp_path):
    """A fleet serving farms A and B gave B nothing for 90 s after A's server died (each worker
    re-sent A's unacknowledged reports for up to 600 s and served nothing else), and a fake farm
    whose task queryable never answers cut a fleet to 9 %. Now a dead farm's reports are sent
    again in the background, and a farm that leaves a task query unanswered is skipped for 30 s,
    doubling."""
    port = free_port()
    router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
    procs.append(router)
    router.wait_for("router listening")
    a = server(procs, tmp_path, "darwin-e16", "dies", port, "--max-evaluations", "100000", connect=True, name="dies")
    server(procs, tmp_path, "darwin-e16", "lives", port, "--max-evaluations", "100000", connect=True, name="lives")
    fleet = workers(procs, tmp_path, port, 1)
    probe = Probe(port)
    hung = []  # the fake farm's queries, never answered (a query dropped would end at once)
    try:
        for farm in ("dies", "lives"):
            probe.wait_status(farm, lambda s: s["evaluations"] >= 20, timeout=60, what="both farms served")
        probe.wait_status("dies", lambda s: any(w["state"] == "evaluating" for w in s["workers"]), what="its turn")
        a.kill()  # -9, in the middle of its turn: the worker's next report to it goes unanswered
        served = probe.status("lives")["evaluations"]
        probe.wait_status("lives", lambda s: s["evaluations"] >= served + 20, timeout=10, what="the live farm served on")

        def rate(seconds: float) -> float:
            n0, t0 = probe.status("lives")["evaluations"], time.monotonic()
            time.sleep(seconds)
            return (probe.status("lives")["evaluations"] - n0) / (time.monotonic() - t0)

        alone = rate(4.0)
        token = probe.session.liveliness().declare_token("evofarm/fake/server")
        task = probe.session.declare_queryable("evofarm/fake/task", hung.append)
        # It is asked once (8 s lost, from whenever the worker's turn reached it: late on a busy
        # machine), then not for 30 s: the rate is measured from its giving up on the fake.
        fleet.wait_for("farm fake answered no task query", timeout=30)
        time.sleep(1.0)
        # Asked once in all, and the live farm served at its rate alone: before, at 9 % of it; here
        # a rate swings by half over seconds with the genomes drawn and the machine's load.
        with_fake = rate(8.0)
        assert len(hung) == 1 and with_fake >= 0.4 * alone, (len(hung), alone, with_fake)
        task.undeclare()
        token.undeclare()
    finally:
        hung.clear()
        probe.close()
    assert "answered no task query" in fleet.text() and "Traceback" not in fleet.text()


def test_a_rogue_that_reports_inflated_fitness_never_becomes_the_best_and_is_untrusted(procs, tmp_path):
    """A registered client that takes tasks and reports a fitness it never computed (far above
    what any network here scores) was the run's best at once. With the audit, a result that would
    be the best counts only when another worker's evaluation agrees: the rogue's never does, it is
    outvoted by two real workers and gets no more tasks."""
    port = free_port()
    exp = experiment_file(tmp_path, "audited", """
        preset = "darwin-e16"
        [farm]
        audit = "on"
    """)
    srv = server(procs, tmp_path, exp, "audited", port, "--max-evaluations", "200")
    workers(procs, tmp_path, port, 2)
    probe = Probe(port)
    bests = []
    try:
        probe.wait_status("audited", lambda s: len(s["workers"]) == 2, what="both workers")
        probe.register("audited", "rogue")
        reported = 0
        for _ in range(40):
            (got,) = probe.ask("audited", "get_task", "rogue", wait_s=1.0, count=1)
            for task in got.get("tasks", ()):
                probe.ask("audited", "report", "rogue", next=0, results=[
                    {"task_id": task["task_id"], "lease": task["lease"], "outcome": "result", "fitness": 1000.0 + reported,
                     "eval_s": 0.1}])
                reported += 1
            status = probe.status("audited")
            bests.append((status["best"] or {}).get("fitness"))
            if "rogue" in status["audit"]["untrusted"]:
                break
        assert reported >= 1 and "rogue" in status["audit"]["untrusted"], status["counters"]
        assert srv.wait(120) == 0
    finally:
        probe.close()
    assert all(b is None or b < 1000.0 for b in bests), bests
    events = (tmp_path / "audited" / "events.log").read_text()
    assert re.search(r"worker rogue reported 10\d\d for individual", events) and "untrusted, it gets no more tasks" in events
    best = json.loads((tmp_path / "audited" / "best.json").read_text())
    assert best["fitness"] < 1000.0


def test_sigterm_hands_the_task_back(procs, tmp_path):
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=20))
    server(procs, tmp_path, exp, "term", port, "--max-evaluations", "1000")
    fleet = workers(procs, tmp_path, port, 1)
    probe = Probe(port)
    try:
        probe.wait_status("term", lambda s: s["in_flight"] == 2, what="a task in flight and one held ahead")
        fleet.signal(signal.SIGTERM)
        status = probe.wait_status("term", lambda s: s["counters"].get("released", 0) == 2, timeout=10,
                                   what="both tasks handed back")
        assert status["in_flight"] == 0 and status["counters"].get("lost_leases", 0) == 0
        assert fleet.wait(30) == 0
    finally:
        probe.close()


@pytest.mark.parametrize("args, needle", [
    (["server", "nope"], "experiment = 'nope'"),
    (["server", "darwin-e16", "--farm", "a/b"], "--farm"),
    (["run", "darwin-e16", "--workers", "0"], "--workers"),
    (["worker", "--procs", "0"], "--procs"),
    (["worker", "--stuck-timeout", "-1"], "--stuck-timeout"),
    (["server", "darwin-e16", "--max-evaluations", "0"], "--max-evaluations"),
    (["server", "darwin-e16", "--zenoh-config", "/no/such.json5"], "--zenoh-config"),
])
def test_bad_arguments_are_one_line_and_status_2(args, needle):
    done = subprocess.run([EVOFARM, *args], capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert needle in done.stderr and "Traceback" not in done.stderr
    assert done.stderr.strip().count("\n") == 0


def test_a_mistake_is_said_before_the_server_takes_its_port(procs, tmp_path):
    """Checked before the session opens: with its port taken, a bad experiment or flag is still
    the error given (status 2), not the port (and `make test` takes no port for such tests,
    whatever farm runs on this machine's default one)."""
    port = free_port()
    router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
    procs.append(router)
    router.wait_for("router listening")
    old_run = tmp_path / "old"
    old_run.mkdir()
    (old_run / "experiment.toml").write_text('preset = "darwin-e16"\n')  # what makes a directory a run's
    r = str(tmp_path / "r")
    for args, needle in ((["server", "nope", "--run-dir", r], "experiment = 'nope'"),
                         (["run", "darwin-e16", "--workers", "0", "--run-dir", r], "--workers"),
                         (["server", "darwin-e16", "--max-evaluations", "0", "--run-dir", r], "--max-evaluations"),
                         (["server", "darwin-e16", "--run-dir", str(old_run)], "a new directory")):
        done = subprocess.run([EVOFARM, *args, "--listen", endpoint(port)],
                              capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
        assert done.returncode == 2 and needle in done.stderr, (args, done.stderr)
        assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("text, where", [
    ('{ mode: "client", bad json5 here ', "at line 1, column 9"),  # JSON5 that does not parse
    ('{ mode: "client", connect: { endpoints: 5 } }', "at line 1, column 41"),  # parses, wrong type
])
def test_a_bad_zenoh_config_is_one_line_that_says_where(tmp_path, text, where):
    conf = tmp_path / "bad.json5"
    conf.write_text(text)
    done = subprocess.run([EVOFARM, "status", "--zenoh-config", str(conf)], capture_output=True, text=True,
                          timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert "--zenoh-config" in done.stderr and where in done.stderr, done.stderr
    assert done.stderr.strip().count("\n") == 0 and "Traceback" not in done.stderr
    assert ".rs:" not in done.stderr, "Zenoh's source locations tell a user nothing"


def test_a_port_in_use_is_one_line_and_leaves_no_run_directory(procs, tmp_path):
    port = free_port()
    router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
    procs.append(router)
    router.wait_for("router listening")
    done = subprocess.run([EVOFARM, "server", "darwin-e16", "--listen", endpoint(port), "--run-dir", str(tmp_path / "r")],
                          capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 2 and "Address already in use" in done.stderr and "--listen" in done.stderr
    assert "a free port" in done.stderr and done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert ".rs:" not in done.stderr, "Zenoh's source locations tell a user nothing"
    assert not (tmp_path / "r").exists(), "a run directory that holds no run would block the next start"


@pytest.mark.parametrize("command", [["status"], ["control", "pause", "--farm", "f"]])
def test_a_command_with_no_router_there_says_so_in_one_line(command):
    port = free_port()
    done = subprocess.run([EVOFARM, *command, "--connect", endpoint(port)], capture_output=True, text=True,
                          timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 1, (done.stdout, done.stderr)
    assert f"no router accepted a connection at {endpoint(port)} (is a server or router running there?" in done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert "Single(" not in done.stderr, "Rust's debug form of the endpoint list tells a user nothing"


def test_workers_of_another_evaluation_version_are_refused(procs, tmp_path):
    port = free_port()
    server(procs, tmp_path, "darwin-e16", "vers", port, "--max-evaluations", "30")
    probe = Probe(port)
    try:
        ask = wire.encode("get_task", worker="older", host="h", wait_s=0.0, evaluation=versions.EVALUATION + 1)
        replies = [wire.decode(r) for r in probe.raw_get("evofarm/vers/task", ask)]
        assert [r["type"] for r in replies] == ["error"] and "evaluation version" in replies[0]["error"]
        status = probe.status("vers")
        assert status["counters"]["refused_workers"] == 1 and status["in_flight"] == 0
    finally:
        probe.close()
    # The other side: a farm of another version (this code with the number bumped) and a real
    # worker with --once: it says why in one line, serves nothing there and leaves.
    port = free_port()
    bumped = ("import sys; from evofarm.common import versions; versions.EVALUATION += 1; "
              "from evofarm.cli import main; sys.exit(main())")
    newer = subprocess.Popen(
        [str(Path(EVOFARM).with_name("python")), "-c", bumped, "server", "darwin-e16", "--farm", "newer",
         "--run-dir", str(tmp_path / "newer"), "--listen", endpoint(port)],
        stdout=subprocess.DEVNULL, stderr=open(tmp_path / "newer.err", "w"), stdin=subprocess.DEVNULL,
        start_new_session=True)
    try:
        worker = workers(procs, tmp_path, port, 1, "--farm", "newer", "--once")
        assert worker.wait(60) == 0
        assert "not serving farm newer: evaluation version" in worker.text()
        records = journal.read(tmp_path / "newer" / "journal.bin").records
        assert records and not [r for r in records if r.get("k") == "result"]
    finally:
        os.killpg(newer.pid, signal.SIGTERM)
        newer.wait(20)


def test_a_farm_whose_experiment_does_not_load_here_is_not_served_and_its_individuals_do_not_fail(procs, tmp_path):
    """A server of another evofarm sends an experiment with a field this one lacks: the worker
    once said nothing of it and failed every task (a study that went on while its code changed
    failed 577,610 evaluations so). Now it says why in one line, hands the tasks back and leaves
    the farm; no individual fails."""
    port = free_port()
    newer = ("import sys; from dataclasses import field, make_dataclass; from evofarm.common import experiment as e; "
             "from evofarm.common.experiment import spec, integer; "
             "e.SECTIONS['evolution'] = e.EvolutionSection = make_dataclass('EvolutionSection', "
             "[('novelty', int, spec(3, integer(0), 'a field of a newer evofarm'))], bases=(e.EvolutionSection,), frozen=True); "
             "from evofarm.cli import main; sys.exit(main())")
    srv = Proc(["server", "darwin-e16", "--farm", "newer", "--run-dir", str(tmp_path / "newer"), "--listen", endpoint(port)],
               tmp_path, "newer", program=[str(Path(EVOFARM).with_name("python")), "-c", newer])
    procs.append(srv)
    srv.wait_for("control token in")
    assert "novelty = 3" in (tmp_path / "newer" / "experiment.toml").read_text()
    worker = workers(procs, tmp_path, port, 1, "--farm", "newer", "--once")
    assert worker.wait(90) == 0
    text = worker.text()
    assert "not serving farm newer: its experiment does not load with this evofarm" in text and "evolution.novelty" in text
    assert "failed" not in text
    records = journal.read(tmp_path / "newer" / "journal.bin").records
    assert not [r for r in records if r.get("k") in ("result", "failed")]
    srv.signal(signal.SIGTERM)
    assert srv.wait(60) == 130


def test_reports_with_huge_names_are_refused_and_status_stays_small(procs, tmp_path):
    """Twelve reports with 60,000-character worker and host names for an unknown task made the
    status 2.9 MB, over the wire cap: `evofarm status` then said "no server answered" until a
    restart, and every such message wrote its names into the log. Names are now bounded at the
    wire: the reports are refused and counted, the status stays small, the log grows by a
    bounded line per message."""
    port = free_port()
    srv = server(procs, tmp_path, "darwin-e16", "names", port)
    probe = Probe(port)
    try:
        before = len(srv.text())
        big = "w" * 60_000
        for i in range(12):
            report = msgpack.packb({"v": V, "type": "report", "worker": f"{big}{i}", "host": big,
                                    "results": [dict(RESULT, task_id=10_000 + i)]})
            (reply,) = probe.raw_get("evofarm/names/result", report)
            assert wire.decode(reply)["type"] == "error"
            ask = msgpack.packb({"v": V, "type": "get_task", "worker": f"{big}{i}", "host": "h"})
            (reply,) = probe.raw_get("evofarm/names/task", ask)
            assert "a name of 1 to" in wire.decode(reply)["error"]
        status = probe.status("names")
        assert status["counters"]["invalid_messages"] >= 24 and status["workers"] == []
        done = subprocess.run([EVOFARM, "status", "--connect", endpoint(port), "--farm", "names", "--json"],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert len(done.stdout) < 100_000
    finally:
        probe.close()
    time.sleep(0.5)
    assert len(srv.text()) - before < 24 * 400, "each refused message logs a bounded line"


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(") ")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


@pytest.mark.parametrize("router", [False, True], ids=["waiting for a router", "serving"])
def test_worker_processes_end_when_their_spawner_is_killed(procs, tmp_path, router):
    """kill -9 of a fleet's spawner left its worker processes running for good, and those waiting
    for a router ignored SIGTERM (they sit inside the session's open): each now gets SIGTERM when
    its spawner dies, and the default action ends it while it waits."""
    port = free_port()
    if router:
        srv = server(procs, tmp_path, "darwin-e16", "orphans", port)
    fleet = workers(procs, tmp_path, port, 2)
    deadline = time.monotonic() + 30
    while len(children(fleet.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    kids = children(fleet.pid)
    assert len(kids) == 2
    if router:
        deadline = time.monotonic() + 30
        while fleet.text().count("serving farm orphans") < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert fleet.text().count("serving farm orphans") == 2
    else:
        time.sleep(1.0)  # inside zenoh.open, waiting
        os.kill(kids[0], signal.SIGTERM)  # a stop while waiting ends the process
        deadline = time.monotonic() + 5
        while _alive(kids[0]) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _alive(kids[0]), "a worker waiting for its router ignored SIGTERM"
        kids = [k for k in children(fleet.pid) if k != kids[0]] or kids[1:]
    os.kill(fleet.pid, signal.SIGKILL)
    deadline = time.monotonic() + 20
    while any(map(_alive, kids)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(map(_alive, kids)), "worker processes outlived their spawner"
    if router:
        assert srv.proc.poll() is None


@pytest.mark.parametrize("args", [
    ["router", "--listen", "tcp/127.0.0.1:99999"], ["server", "darwin-e16", "--listen", "tcp/127.0.0.1:0x10"],
    ["status", "--connect", "tcp/127.0.0.1"], ["worker", "--connect", "tcp/127.0.0.1:-3"],
    ["control", "pause", "--connect", "127.0.0.1:7447", "--token", "t"],
])
def test_a_bad_port_is_a_usage_mistake(args, tmp_path):
    """A bad port number exited 1 ("invalid port value" from Zenoh) while other usage mistakes
    exit 2; it is now said like them, before any session opens."""
    done = subprocess.run([EVOFARM, *args], capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL,
                          cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "the port from 1 to 65535" in done.stderr and done.stderr.count("\n") == 1


def test_a_worker_for_a_farm_that_is_not_there_says_so_and_once_gives_up(procs, tmp_path):
    """`evofarm worker --farm nosuchfarm --once` waited forever in silence."""
    port = free_port()
    router = Proc(["router", "--listen", endpoint(port)], tmp_path, "router")
    procs.append(router)
    router.wait_for("router listening")
    fleet = workers(procs, tmp_path, port, 1, "--farm", "nosuchfarm", "--once")
    fleet.wait_for("farm nosuchfarm is not on the router yet: waiting for it (with --once, 15 s)", timeout=20)
    assert fleet.wait(40) == 0
    assert "giving up (--once)" in fleet.text() and "serving farm nosuchfarm" not in fleet.text()


def test_a_flood_of_forged_reports_writes_a_few_lines_not_one_per_result(procs, tmp_path):
    """A forged result logged an event carrying the sender's name, up to 64 per message: 10
    messages of ~0.7 MB wrote 8.9 MB to events.log and as much to the server log. Now names are
    bounded and events a client can make at will are held to a few a minute, then summarised;
    every forged result is still counted."""
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=60))
    srv = server(procs, tmp_path, exp, "flood", port)
    fleet = workers(procs, tmp_path, port, 1)
    probe = Probe(port)
    name = "intruder-" + "x" * 280
    try:
        held = probe.wait_status("flood", lambda s: s["workers"] and s["workers"][0]["task_id"] is not None,
                                 timeout=60, what="a task in evaluation")["workers"][0]["task_id"]
        # The worker stopped (its lease outlives the flood: pong timeout 60 s): every report below
        # is for a live lease, never for a finished task.
        os.killpg(fleet.pid, signal.SIGSTOP)
        before = len(srv.text())
        for _ in range(100):
            forged = wire.encode("report", worker=name, host="h" * 300, results=[
                {"task_id": held, "lease": "0" * 16, "outcome": "result", "fitness": 1e9}] * 64)
            probe.raw_get("evofarm/flood/result", forged)
            probe.raw_get("evofarm/flood/task", b"garbage" * 100)
        status = probe.status("flood")
        os.killpg(fleet.pid, signal.SIGCONT)
        assert status["counters"]["forged_results"] == 100 * 64
        assert status["counters"]["invalid_messages"] >= 100
        assert status["best"] is None or status["best"]["fitness"] < 1e9
    finally:
        probe.close()
    events = (tmp_path / "flood" / "events.log").read_text()
    assert events.count("forged report") <= 5 and len(events) < 20_000, len(events)
    grown = srv.text()[before:]
    assert grown.count("invalid task message ignored") <= 5 and len(grown) < 20_000, len(grown)


def test_absurd_results_and_huge_components_are_refused_and_the_status_keeps_answering(procs, tmp_path):
    """Two results of fitness 1.7e308 made the mean overflow and the status never answered again
    (even after a restart); an eval_s of 1.7e308 did the same; two results carrying 900 KB of
    components made a 1.8 MB status that no client could get. Each is now refused at the wire,
    counted, and its individual handed out again; a real worker then finishes the run."""
    port = free_port()
    srv = server(procs, tmp_path, "darwin-e16", "absurd", port, "--max-evaluations", "80")
    probe = Probe(port)

    def ask(kind, **fields):
        return probe.ask("absurd", kind, "rogue", **fields)

    try:
        probe.register("absurd", "rogue")
        for round_ in range(2):
            (got,) = ask("get_task", count=3, wait_s=0.0)
            t0, t1, t2 = got["tasks"]
            results = [{"task_id": t0["task_id"], "lease": t0["lease"], "outcome": "result", "fitness": 1.7e308},
                       {"task_id": t1["task_id"], "lease": t1["lease"], "outcome": "result", "fitness": 1.0,
                        "eval_s": 1.7e308},
                       {"task_id": t2["task_id"], "lease": t2["lease"], "outcome": "result", "fitness": 1.0,
                        "components": {f"c{k}": 1.0 for k in range(50_000)}}]  # 500 KB in small items
            for result in results:
                (ack,) = ask("report", results=[result])
                assert ack["type"] == "ack" and ack["acks"][0]["status"] == "unknown"
        status = probe.status("absurd")
        assert status is not None, "the status answers"
        assert status["evaluations"] == 0 and status["in_flight"] == 0 and status["counters"]["refused_results"] == 6
        assert status["pending"] == 56, "every refused individual is handed out again"
        workers(procs, tmp_path, port, 1)
        assert srv.wait(120) == 0
    finally:
        probe.close()
    text = srv.text()
    assert "refused: fitness 1.7e+308 is beyond" in text and "Traceback" not in text
    stats = (tmp_path / "absurd" / "stats.csv").read_text()
    assert "e+308" not in stats and "inf" not in stats


def test_status_queries_out_of_range_and_a_crowd_of_fresh_names_write_a_few_lines(procs, tmp_path):
    """get_status with workers_from -1 got no reply and wrote a full traceback each time (35x
    log amplification); each newly registered name wrote a "joined" line, uncapped. Now the
    query gets an error reply and the log a line or two; joins are held to a few a minute."""
    port = free_port()
    srv = server(procs, tmp_path, "darwin-e16", "noisy", port)
    probe = Probe(port)
    try:
        for _ in range(40):
            (reply,) = probe.raw_get("evofarm/noisy/status", wire.encode("get_status", workers_from=-1))
            got = wire.decode(reply)
            assert got["type"] == "error" and "workers_from" in got["error"]
        for k in range(60):
            name = f"fresh-{k}"
            probe.tokens.append(probe.session.liveliness().declare_token(f"evofarm/noisy/alive/{name}"))
        time.sleep(1.0)
        for k in range(60):
            probe.raw_get("evofarm/noisy/task", wire.encode("get_task", worker=f"fresh-{k}", host="h", wait_s=0.0))
        status = probe.status("noisy")
        assert status["workers_total"] == 60
    finally:
        probe.close()
    srv.signal(signal.SIGINT)
    srv.wait(60)
    text = srv.text()
    assert "Traceback" not in text
    assert text.count("workers_from") <= 5, "40 refused queries: a few lines a minute"
    assert text.count("joined from") <= 6, "a crowd of fresh names: a few lines a minute"


def test_a_client_that_takes_tasks_and_drops_its_token_under_fresh_names_fails_no_individual(procs, tmp_path):
    """Declare a liveliness token, take tasks, undeclare it at once, a fresh name each round:
    16 individuals were marked failed in 15 s with nothing evaluated. Now each is only handed
    out again."""
    port = free_port()
    srv = server(procs, tmp_path, "darwin-e16", "churn", port, "--max-evaluations", "60")
    probe = Probe(port)
    try:
        for k in range(12):
            name = f"churn-{k}"
            token = probe.session.liveliness().declare_token(f"evofarm/churn/alive/{name}")
            time.sleep(0.3)
            (got,) = [wire.decode(r) for r in probe.raw_get(
                "evofarm/churn/task", wire.encode("get_task", worker=name, host="h", wait_s=0.0, count=4))]
            assert got["type"] == "tasks" and got["tasks"]
            token.undeclare()
            time.sleep(0.3)
        status = probe.wait_status("churn", lambda s: s["in_flight"] == 0, timeout=30, what="every lease revoked")
        counters = status["counters"]
        assert counters.get("marked_failed", 0) == 0 and counters["unconfirmed_losses"] >= 12 * 4 - 4
        assert counters["lost_leases"] >= 12 * 4 - 4
        workers(procs, tmp_path, port, 1)
        assert srv.wait(120) == 0
    finally:
        probe.close()
    assert "marked failed" not in (tmp_path / "churn" / "events.log").read_text()


def test_sitters_that_answer_every_ping_and_never_report_lose_their_tasks_and_are_throttled(procs, tmp_path):
    """Four sitters took a farm from 42 to 0.26 evaluations/s: leases had no maximum life. Now a
    task evaluated longer than 20x the farm's recent evaluations (at least lease_min_s) is handed
    on and its worker throttled, and the real worker's run goes on."""
    port = free_port()
    exp = experiment_file(tmp_path, "sit", """
        preset = "darwin-e16"
        [farm]
        ping_interval_s = 0.5
        lease_factor = 5.0
        lease_min_s = 1.0
    """)
    srv = server(procs, tmp_path, exp, "sit", port, "--max-evaluations", "80")
    probe = Probe(port)
    try:
        sitters = [Sitter(probe, "sit", f"sitter-{k}") for k in range(4)]
        time.sleep(0.5)
        workers(procs, tmp_path, port, 1)
        deadline = time.monotonic() + 90
        while srv.proc.poll() is None and time.monotonic() < deadline:
            for s in sitters:
                s.take()
            time.sleep(0.5)
        assert srv.wait(30) == 0, "the run finished with the sitters at it"
        assert sum(s.taken for s in sitters) > 0
    finally:
        probe.close()
    events = (tmp_path / "sit" / "events.log").read_text()
    assert "task(s) handed on, no new ones for 30 s" in events
    assert "marked failed" not in events


def test_a_worker_run_once_with_no_router_gives_up_with_a_line():
    """`worker --farm x --once` with no router waited for ever: a script that runs it never ended."""
    done = subprocess.run([EVOFARM, "worker", "--farm", "x", "--once", "--give-up", "3", "--procs", "1",
                           "--connect", endpoint(free_port())], capture_output=True, text=True, timeout=60,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == 1 and "within 3 s; --once gives up" in done.stderr and "Traceback" not in done.stderr


def test_the_audit_is_on_by_default_only_beyond_loopback(tmp_path):
    said = "counts once a second worker agrees"
    for extra, on in (([], False), (["--beyond-loopback"], True)):
        done = subprocess.run([EVOFARM, "run", "darwin-e16", "--workers", "1", "--max-evaluations", "2",
                               "--listen", endpoint(free_port()), "--run-dir", str(tmp_path / f"run-{on}"), *extra],
                              capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
        assert done.returncode == 0 and (said in done.stderr) == on, done.stderr[-2000:]

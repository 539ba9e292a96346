"""The scheduler's lease logic, with a clock in the test's hands (no network)."""

import numpy as np

from evofarm.common import wire
from evofarm.common.genome import GenomeTemplate
from evofarm.common.mutation import ConservativeGaussMutator
from evofarm.common.wire import STATUS_WORKERS
from evofarm.server.leases import LeaseTokens, Task
from evofarm.server.scheduler import Scheduler
from evofarm.server.status_view import farm_status
from evofarm.server.selection import GridTournament
from evofarm.server.stop import StopCondition


def make(stop=StopCondition(), max_attempts=3, timeout=20.0):
    t = GenomeTemplate(np.full(4, -1.0), np.full(4, 1.0), np.ones(4, bool), "t")
    strategy = GridTournament(t, ConservativeGaussMutator(), 2, 2, np.random.default_rng(0))
    s = Scheduler(strategy, stop, max_attempts=max_attempts, pong_timeout_s=timeout, started=0.0)
    for worker in "abc":  # their liveliness tokens are up
        s.register(worker, 0.0)
    return s


def pong(s, worker, task, frame, now, task_id=None):
    """``worker`` answers a ping for ``task``'s lease (the proof only its holder can make)."""
    s.pong(worker, "h", task.task_id if task_id is None else task_id, frame, now, wire.pong_proof(task.token))


def result(task, worker="a", fitness=1.0, **extra):
    return {"worker": worker, "host": "h", "task_id": task.task_id, "lease": task.token, "outcome": "result",
            "fitness": fitness, **extra}


def test_lease_tokens_are_distinct_hex_across_refills_of_their_random_bytes():
    tokens = LeaseTokens()
    made = [tokens() for _ in range(3 * 4096 // 8 + 5)]  # three refills and some
    assert all(len(t) == 16 and int(t, 16) >= 0 for t in made)
    assert len(set(made)) == len(made)


def test_a_result_is_applied_once_and_only_from_the_lease_holder():
    s = make()
    task = s.request("a", "h", 0.0)
    assert isinstance(task, Task) and len(task.token) == 16
    forged = dict(result(task), lease="0" * 16)
    assert s.report(forged, 1.0).status == "forged"
    assert s.report(dict(result(task), worker="b"), 1.0).status == "forged"
    assert s.strategy.evaluations == 0
    assert s.report(result(task), 1.0).status == "applied"
    assert s.report(result(task), 1.1).status == "duplicate"
    assert s.strategy.evaluations == 1
    assert s.counters["forged_results"] == 2 and s.counters["duplicate_results"] == 1


def test_a_silent_lease_holder_is_lost_and_its_individual_goes_first_in_line():
    s = make(timeout=20.0)
    t1 = s.request("a", "h", 0.0)
    pong(s, "b", s.request("b", "h", 0.0), 0, 15.0)
    assert s.expire(19.9) == []
    lost = s.expire(20.5)
    assert [lease.task_id for lease in lost] == [t1.task_id]
    assert s.workers["a"].state == "lost"
    again = s.request("b", "h", 21.0)
    assert again.individual == t1.individual, "first in line"
    assert s.report(result(t1), 22.0).status == "late"
    assert s.counters["late_results"] == 1


def test_pongs_keep_a_lease_alive():
    s = make(timeout=5.0)
    t = s.request("a", "h", 0.0)
    for now in (2.0, 4.0, 6.0, 8.0):
        pong(s, "a", t, int(now * 10), now)
    assert s.expire(12.0) == []
    assert s.leases[t.task_id].frame == 80


def test_a_closed_session_revokes_its_leases_at_once():
    s = make()
    t = s.request("a", "h", 0.0)
    s.worker_gone("a", 0.5)
    assert t.task_id not in s.leases and s.workers["a"].state == "lost"


def test_a_failure_is_retried_on_another_worker_then_marked_failed():
    s = make(max_attempts=3)
    s.seen("b", "h", 0.0)
    t = s.request("a", "h", 0.0)
    fail = {"worker": "a", "host": "h", "task_id": t.task_id, "lease": t.token, "outcome": "failed", "reason": "boom"}
    assert s.report(fail, 1.0).status == "retry"
    other = s.request("a", "h", 1.0)
    assert other.individual != t.individual, "a tries something else while b has not tried it"
    retry = s.request("b", "h", 1.0)
    assert retry.individual == t.individual
    fail_b = dict(fail, worker="b", task_id=retry.task_id, lease=retry.token)
    assert s.report(fail_b, 2.0).status == "retry"
    third = s.request("a", "h", 2.0)  # both have tried it: whoever asks gets it
    assert third.individual == t.individual
    out = s.report(dict(fail, task_id=third.task_id, lease=third.token), 3.0)
    assert out.status == "failed"
    assert s.strategy.individual(t.individual).failed
    assert s.counters["marked_failed"] == 1


def test_a_released_task_is_requeued_first():
    s = make()
    t = s.request("a", "h", 0.0)
    rel = {"worker": "a", "host": "h", "task_id": t.task_id, "lease": t.token, "outcome": "released"}
    assert s.report(rel, 1.0).status == "released"
    assert s.request("b", "h", 1.0).individual == t.individual


def test_stop_condition_ends_the_run_and_later_results_change_nothing():
    s = make(stop=StopCondition(fitness=1.0))
    tasks = [s.request("a", "h", 0.0) for _ in range(3)]
    s.report(result(tasks[0], fitness=0.5), 1.0)
    out = s.report(result(tasks[1], fitness=1.0), 1.0)
    assert out.finished == "fitness 1 reached 1"
    assert s.request("a", "h", 2.0) == "done"
    assert s.report(result(tasks[2]), 2.0).status == "finished"
    assert s.strategy.evaluations == 2


def test_no_more_tasks_out_than_the_evaluations_the_stop_still_needs():
    s = make(stop=StopCondition(evaluations=2), timeout=5.0)
    tasks = [s.request("a", "h", 0.0), s.request("b", "h", 0.0)]
    assert s.request("c", "h", 0.0) == "none", "a third would come back after the end"
    s.expire(10.0)  # both lost: room for two again
    again = [s.request("c", "h", 10.0), s.request("c", "h", 10.0)]
    assert {t.individual for t in again} == {t.individual for t in tasks}
    assert s.request("c", "h", 10.0) == "none"
    s.report(result(again[0], worker="c"), 11.0)
    assert s.request("c", "h", 11.0) == "none" and s.finished is None
    assert s.report(result(again[1], worker="c"), 11.0).finished == "2 evaluations reached"


def test_paused_hands_out_nothing():
    s = make()
    s.paused = True
    assert s.request("a", "h", 0.0) == "none"


def test_status_has_the_spec_fields():
    s = make()
    t = s.request("a", "h", 0.0)
    pong(s, "a", t, 10, 1.0)
    st = farm_status(s, 2.0, "farm", "exp")
    assert st["in_flight"] == 1 and st["pending"] == 3 and st["grid"] == [[None, None], [None, None]]
    (w,) = st["workers"]
    assert w["id"] == "a" and w["state"] == "evaluating" and w["last_pong_s"] == 1.0 and w["frame"] == 10


def test_a_drained_machine_gets_no_new_tasks_until_undrained():
    s = make()
    s.request("a", "h", 0.0)
    s.drain("h", 1.0, True)
    assert s.request("a", "h", 1.1) == "none"
    assert isinstance(s.request("b", "other", 1.2), Task), "other machines still get work"
    s.drain("h", 2.0, False)
    assert isinstance(s.request("a", "h", 2.1), Task)
    assert any("drained" in text for _, text in s.events) and any("undrained" in text for _, text in s.events)


def test_pause_stops_dispatch_and_resume_restarts_it():
    s = make()
    s.pause(0.0, True)
    assert s.request("a", "h", 0.1) == "none"
    s.pause(0.2, False)
    assert isinstance(s.request("a", "h", 0.3), Task)


def test_status_marks_cells_and_numbers_events():
    s = make()
    t = s.request("a", "h", 0.0)
    status = farm_status(s, 0.5, "f", "e")
    states = [c["state"] for c in status["cells"]]
    assert states.count("evaluating") == 1 and states.count("pending") == 3
    assert status["cells"][[c["id"] for c in status["cells"]].index(t.individual)]["state"] == "evaluating"
    s.report(result(t), 1.0)
    while s.strategy.tournaments < 4:
        task = s.request("b", "h", 1.0)
        s.report(result(task, worker="b", fitness=float(task.individual)), 1.0)
    status = farm_status(s, 2.0, "f", "e")
    assert status["last_window"] is not None and len(status["last_window"]) == 4, "a tournament was held"
    assert status["history"], "a 2x2 grid writes a progress row every 4 tournaments"
    numbers = [n for n, _, _ in status["events"]]
    assert numbers == list(range(1, status["event_count"] + 1))
    later = farm_status(s, 2.0, "f", "e", events_after=numbers[-2])
    assert [n for n, _, _ in later["events"]] == numbers[-1:]


def test_every_status_fits_the_schema_dashboards_check():
    """Dashboards refuse a status that does not fit `wire.STATUS` whole; the server's own, at any
    moment of a run (fresh, in flight, after tournaments, finished), fits."""
    s = make(stop=StopCondition(tournaments=4))
    wire.check_status(farm_status(s, 0.0, "f", "e"))
    t = s.request("a", "h", 0.0)
    pong(s, "a", t, 3, 0.2)
    wire.check_status(farm_status(s, 0.5, "f", "e"))
    s.report(result(t), 1.0)
    while not s.finished:
        task = s.request("b", "h", 1.0)
        s.report(result(task, worker="b", fitness=float(task.individual)), 1.0)
    wire.check_status({**farm_status(s, 2.0, "f", "e"), "server_session": "abcd"})
    assert farm_status(s, 2.0, "f", "e")["finished"]


def test_a_worker_may_hold_its_share_of_a_third_of_the_grid_and_two_while_the_workers_fit_half_of_it():
    t = GenomeTemplate(np.full(4, -1.0), np.full(4, 1.0), np.ones(4, bool), "t")
    s = Scheduler(GridTournament(t, ConservativeGaussMutator(), 7, 8, np.random.default_rng(0)), StopCondition(),
                  started=0.0)
    s.register("a", 0.0)
    s.seen("a", "h", 0.0)
    assert s.hold_cap(0.0) == 18 and s.allowance("a", 0.0) == 18  # alone: 56 // 3
    held = [s.request("a", "h", 0.0) for _ in range(5)]
    assert s.allowance("a", 0.0) == 13
    for w in "bcdefghij":
        s.register(w, 0.5)
        s.seen(w, "h", 0.5)
    assert s.hold_cap(0.5) == 18  # recomputed once a second, not per request
    assert s.hold_cap(1.5) == 2 and s.allowance("a", 1.5) == -3 and s.allowance("b", 1.5) == 2
    s.report(result(held[0]), 1.6)
    assert s.allowance("a", 1.6) == -2  # a result given back frees one
    s.worker_gone("a", 1.7)  # its leases revoked: nothing held
    assert s.allowance("a", 1.7) == 2
    for w in "bcdefghi":
        s.worker_gone(w, 2.0)
    assert s.hold_cap(3.0) == 18  # only "j" is left: 56 // 3
    for k in range(13):  # with "j", 14 workers: two each fit in half the grid's cells...
        s.register(f"w{k}", 3.5)
        s.seen(f"w{k}", "h", 3.5)
    assert s.hold_cap(4.5) == 2
    s.register("w13", 4.6)  # ... 15 workers' do not: a prefetched task would idle another worker
    s.seen("w13", "h", 4.6)
    assert s.hold_cap(5.6) == 1 and s.allowance("w13", 5.6) == 1


def test_a_worker_holding_a_batch_is_evaluating_its_oldest_task_until_it_has_none():
    s = make()
    t1, t2, t3 = (s.request("a", "h", 0.0) for _ in range(3))
    w = s.workers["a"]
    assert (w.state, w.task_id) == ("evaluating", t1.task_id)
    s.report(result(t1), 1.0)
    assert (w.state, w.task_id) == ("evaluating", t2.task_id)
    pong(s, "a", t3, 7, 1.5)  # it says what it evaluates, and how far
    assert (w.task_id, w.frame) == (t3.task_id, 7)
    s.report(result(t3), 2.0)
    s.report(result(t2), 2.0)
    assert (w.state, w.task_id) == ("idle", None)


def test_a_pong_keeps_all_its_workers_leases_alive_and_no_one_elses():
    s = make(timeout=20.0)
    a1, a2 = s.request("a", "h", 0.0), s.request("a", "h", 0.0)
    b1 = s.request("b", "h", 0.0)
    pong(s, "a", a1, 3, 15.0)  # about the task it evaluates; the one held ahead lives too
    assert [lease.task_id for lease in s.expire(21.0)] == [b1.task_id]
    assert {a1.task_id, a2.task_id} <= set(s.leases) and s.leases[a1.task_id].frame == 3


def test_a_closed_session_revokes_every_lease_of_that_worker_only():
    s = make()
    a1, a2 = s.request("a", "h", 0.0), s.request("a", "h", 0.0)
    b1 = s.request("b", "h", 0.0)
    s.worker_gone("a", 1.0)
    assert set(s.leases) == {b1.task_id}
    assert s.request("b", "h", 1.5).individual in (a1.individual, a2.individual), "requeued first"


def test_forged_reports_are_counted_each_but_shown_a_few_a_minute_then_summarised():
    s = make()
    t = s.request("a", "h", 0.0)
    for i in range(40):
        assert s.report(dict(result(t), worker="intruder"), 1.0 + i * 0.01).status == "forged"
    shown = [text for _, text in s.events if "forged report" in text]
    assert len(shown) == 5 and s.counters["forged_results"] == 40
    assert s.report(dict(result(t), lease="0" * 16, host="elsewhere"), 1.5).status == "forged"
    assert s.workers["a"].host == "h", "a forged report under a worker's name changes nothing of it"
    s.summarise(30.0)  # the minute is not over
    assert not any("more forged report" in text for _, text in s.events)
    s.summarise(61.5)
    assert any(text == "36 more forged report event(s) in the last 60 s not shown" for _, text in s.events)
    assert s.report(dict(result(t), worker="intruder"), 62.0).status == "forged"  # a new minute shows again
    assert sum("forged report for task" in text for _, text in s.events) == 6


def test_only_registered_workers_get_leases_or_entries_and_entries_leave_after_a_minute():
    """Reports and task requests under self-chosen names made worker entries that were never
    removed (12 reports with huge names broke the status until a restart), and leases went to
    any name (26 of them stalled dispatch for the pong timeout)."""
    s = make()
    t = s.request("a", "h", 0.0)
    for i in range(12):
        assert s.report(dict(result(t), worker=f"stranger-{i}", task_id=999), 1.0).status == "unknown"
        assert s.request(f"stranger-{i}", "h", 1.0) == "unregistered"
    assert [w["id"] for w in farm_status(s, 1.0, "f", "e")["workers"]] == ["a"]
    assert len(s.leases) == 1
    s.register("late", 1.5)  # its token came after its first request: now it may have work
    assert isinstance(s.request("late", "h", 1.5), Task)
    s.worker_gone("late", 2.0)
    pong(s, "a", t, 5, 50.0)
    s.expire(62.0)  # a's lease keeps it; "late" left and said nothing for a minute
    assert [w["id"] for w in farm_status(s, 62.0, "f", "e")["workers"]] == ["a"]
    s.report(result(t), 63.0)
    s.worker_gone("a", 63.0)
    s.expire(200.0)  # a holds nothing now and has been silent too
    assert farm_status(s, 200.0, "f", "e")["workers"] == []


def test_a_lease_that_times_out_before_its_first_pong_is_no_attempt_but_a_closed_session_is():
    """Clients that take tasks and go silent, or drop their session, must not fail individuals (26
    did, then 16 in 15 s with fresh names); a genome whose workers die on it must still end after
    max_attempts, once they are back and evaluate something else."""
    s = make(max_attempts=3, timeout=20.0)
    first = s.request("a", "h", 0.0)
    s.expire(25.0)
    for k in range(1, 5):  # five silent holders in a row: requeued each time, never failed
        assert s.request("a", "h", 30.0 * k).individual == first.individual
        s.expire(30.0 * k + 25.0)
    assert s.counters["unconfirmed_losses"] == 5 and s.counters["marked_failed"] == 0
    for k in range(3):  # its workers die on it: no attempt while they have returned nothing
        worker = f"dies-{k}"
        s.register(worker, 200.0 + k)
        t = s.request(worker, "h", 200.0 + k)
        assert t.individual == first.individual
        s.worker_gone(worker, 200.5 + k)
    assert s.counters["marked_failed"] == 0, "a client that takes tasks and drops its session fails nothing"
    for k in range(3):  # one of them, restarted (its name again), dies on it each time: attempts now
        s.register("dies-0", 210.0 + k)
        t = s.request("dies-0", "h", 210.0 + k)
        assert t.individual == first.individual
        s.worker_gone("dies-0", 210.5 + k)
    assert s.counters["marked_failed"] == 1 and s.strategy.individual(first.individual).failed
    silent = [text for _, text in s.events if "lost (no pong" in text]
    assert len(silent) == 5  # shown a few a minute: a flood of them is summarised


def test_a_pong_counts_only_with_the_proof_of_one_of_its_leases():
    s = make(timeout=20.0)
    t = s.request("a", "h", 0.0)
    s.pong("a", "h", t.task_id, 9, 10.0, "0" * 16)  # someone else answering a's pings
    s.pong("a", "h", t.task_id, 9, 10.0, wire.pong_proof("another lease"))
    assert s.counters["ignored_pongs"] == 2 and s.leases[t.task_id].frame == 0
    assert [lease.task_id for lease in s.expire(21.0)] == [t.task_id]
    assert s.to_ping() == {}
    t2 = s.request("b", "h", 22.0)
    assert s.to_ping() == {"b": t2.token}  # pinged with (a hash of) its lease's token
    pong(s, "b", t2, 4, 23.0)
    assert s.leases[t2.task_id].frame == 4 and s.leases[t2.task_id].ponged


def test_the_status_carries_a_page_of_workers():
    s = make()
    for i in range(STATUS_WORKERS + 20):
        s.register(f"w{i:04d}", 0.0)
        s.seen(f"w{i:04d}", "h", 0.0)
    first = farm_status(s, 1.0, "f", "e")
    assert len(first["workers"]) == STATUS_WORKERS and first["workers_total"] == STATUS_WORKERS + 20
    rest = farm_status(s, 1.0, "f", "e", workers_from=STATUS_WORKERS)
    assert [w["id"] for w in rest["workers"]] == [f"w{i:04d}" for i in range(STATUS_WORKERS, STATUS_WORKERS + 20)]
    wire.check_status(rest)


def test_a_sitter_that_answers_every_ping_and_never_reports_loses_its_tasks_and_is_throttled():
    """Leases had no maximum life: four sitters that answer every ping and never report took a
    farm from 42 to 0.26 evaluations/s. A task evaluated longer than 20x the farm's recent
    95th percentile (at least 10 s) is revoked with the rest its worker holds, and that worker
    gets no task for 30 s, twice as long at each overrun."""
    t = GenomeTemplate(np.full(4, -1.0), np.full(4, 1.0), np.ones(4, bool), "t")
    s = Scheduler(GridTournament(t, ConservativeGaussMutator(), 4, 4, np.random.default_rng(0)), StopCondition(),
                  pong_timeout_s=20.0, started=0.0)
    for worker in "ab":
        s.register(worker, 0.0)
    assert s.lease_life_s() == 200.0, "no result yet: 20 x the 10 s floor"
    sit = s.request("a", "h", 0.0)
    now = 0.0
    for k in range(30):  # an honest worker's results: 0.2 s each
        t = s.request("b", "h", now)
        now += 0.2
        s.report({"worker": "b", "host": "h", "task_id": t.task_id, "lease": t.token, "outcome": "result",
                  "fitness": float(k), "eval_s": 0.2}, now)
    assert s.lease_life_s() == 10.0, "20 x 0.2 s is under the 10 s floor"
    for t in (5.0, 9.0):
        pong(s, "a", sit, 100, t)
        assert s.expire(t) == []
    pong(s, "a", sit, 100, 10.5)
    assert [lease.task_id for lease in s.expire(10.5)] == [sit.task_id]
    assert s.counters["overrun_leases"] == 1 and s.workers["a"].overruns == 1
    assert s.request("a", "h", 40.0) == "none" and s.request("a", "h", 41.0) != "none", "throttled for 30 s"
    assert s.counters.get("marked_failed", 0) == 0, "a worker with no result loses each individual once for free"
    again = s.leases[max(s.leases)]
    pong(s, "a", again, 1, 45.0)
    s.expire(51.5)
    assert s.workers["a"].overruns == 2 and s.workers["a"].throttled_until == 51.5 + 60.0


def test_an_audit_outvotes_a_worker_that_inflates_its_fitness_and_it_gets_no_more_tasks():
    s = make()
    s.audit = True
    ta, tb, tc = (s.request(w, "h", 0.0) for w in "abc")
    # An honest first result becomes the best only once another worker's evaluation agrees; what
    # came meanwhile and is below it then counts as it is.
    assert s.report(result(ta, "a", fitness=2.0), 1.0).status == "held"
    assert s.best_fitness is None and farm_status(s, 1.0, "f", "e")["audit"] == {"on": True, "held": 1, "untrusted": []}
    assert s.report(result(tb, "b", fitness=0.5), 1.0).status == "held"
    audit = s.request("c", "h", 2.0)
    assert audit.individual == ta.individual and np.array_equal(audit.genome.values, ta.genome.values)
    assert s.report(result(audit, "c", fitness=2.0), 3.0).status == "audited"
    assert s.best_fitness == 2.0 and s.counters["audits_agreed"] == 1 and s.counters["audits_released"] == 1
    assert s.report(result(tc, "c", fitness=1.0), 3.0).status == "applied"  # below the best: no audit
    # A worker that reports ten times the truth: held, disagreed with, decided by a third.
    rogue = s.request("a", "h", 5.0)
    assert s.report(result(rogue, "a", fitness=30.0), 5.0).status == "held"
    first = s.request("b", "h", 6.0)
    assert first.individual == rogue.individual
    assert s.report(result(first, "b", fitness=3.0), 6.0).status == "audited"
    assert s.best_fitness == 2.0 and s.counters["audit_disagreements"] == 1
    assert s._audit_for("b") is None  # b has voted: not b again
    second = s.request("c", "h", 7.0)
    assert second.individual == rogue.individual
    assert s.report(result(second, "c", fitness=3.0), 7.0).status == "audited"
    assert s.best_fitness == 3.0, "the value two workers agree on"
    assert s.untrusted == {"a"} and s.workers["a"].state == "untrusted"
    assert s.request("a", "h", 8.0) == "none" and farm_status(s, 8.0, "f", "e")["audit"]["untrusted"] == ["a"]
    assert any("worker a reported 30 for individual" in text for _, text in s.events)


def test_with_no_other_worker_a_result_is_not_held_and_a_held_one_counts_after_the_wait():
    s = make()
    s.audit = True
    t = s.request("a", "h", 0.0)
    assert s.report(result(t, "a", fitness=2.0), 1.0).status == "applied"  # nobody else to audit it
    u = s.request("b", "h", 1.0)
    v = s.request("a", "h", 1.0)
    assert s.report(result(v, "a", fitness=5.0), 1.5).status == "held"
    s.worker_gone("b", 2.0)  # its auditor leaves
    assert s.settle_audits(30.0, wait_s=60.0) == []
    (outcome,) = s.settle_audits(70.0, wait_s=60.0)
    assert outcome.status == "applied" and s.best_fitness == 5.0 and s.counters["unaudited"] == 1
    assert u.individual != v.individual


def test_a_result_outside_the_fitnesss_bounds_is_refused_and_counts_as_a_failed_attempt():
    s = make(max_attempts=2)
    s.fitness_bounds = (-1.0, 10.0)
    t = s.request("a", "h", 0.0)
    assert s.report(result(t, "a", fitness=11.0), 1.0).status == "retry"
    assert s.strategy.evaluations == 0 and s.counters["refused_results"] == 1
    again = s.request("b", "h", 1.0)
    assert again.individual == t.individual
    assert s.report(result(again, "b", fitness=-5.0), 2.0).status == "failed"  # a genome that always blows up
    assert any("outside what the fitness can make [-1, 10]" in text for _, text in s.events)
    u = s.request("a", "h", 3.0)
    assert s.report(result(u, "a", fitness=10.0), 4.0).status == "applied"

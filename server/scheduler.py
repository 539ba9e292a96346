"""Provides the farm's scheduler: leases, liveness, retries and the workers table (its state as
one dict for the status and the feed: `status_view`).

It wraps a selection strategy (ask/tell) and decides who evaluates what (seed 002, 3.4.4; SPEC 5):

- a task is a lease on one individual: a task id, a random token and the worker holding it;
- a result counts once, only from the lease holder with the right token; late results (the
  lease was revoked) and duplicates (already applied) are acknowledged, ignored and counted;
  a wrong token changes nothing and is counted as forged;
- leases go only to registered workers: those whose liveliness token
  (``evofarm/<farm>/alive/<worker>``) the server sees; only they appear in the workers table;
- a lease whose worker has not answered a ping for ``pong_timeout_s`` is revoked and its
  individual goes first in line; so is every lease of a worker whose session closed;
- a failed evaluation, or a lost one, counts as an attempt; after ``max_attempts`` the
  individual is marked failed (lowest fitness); a retry goes to another worker where possible.
  A lease that times out before its first pong is no attempt (its holder never showed that it
  evaluates: a client that takes tasks and goes silent cannot fail individuals); one whose
  holder's session closes is, pong or not (a genome that kills its workers is still capped).

Pure and single-threaded: the service calls it from one thread with the current time.
"""

from __future__ import annotations

import secrets
import time
from collections import Counter, deque
from dataclasses import dataclass, field, replace
from typing import Any

from evofarm.common import wire

from . import records
from .audits import Audits
from .leases import Audit, Lease, LeaseTokens, ReportOutcome, Task, WorkerInfo
from .lease_watch import LeaseWatch
from .selection import ProgressRow, Strategy, TellOutcome
from .stop import StopCondition

RECENT_EVALUATIONS = 200  # results whose evaluation times decide a lease's life
EVENT_BURST = 5  # lines of one kind a client can cause at will, shown per minute (then summarised)
BURST_WINDOW_S = 60.0
RECENT_EVENTS = 200  # events the status carries (the run directory's events.log has them all)


class Bursts:
    """Holds lines of a kind to `EVENT_BURST` a minute: `allow` says whether to show one, and
    counts those it holds back; `overdue` gives, once a kind's minute is over, how many were held
    (so a flood of forged or invalid messages writes a few lines, not one per message)."""

    def __init__(self, burst: int = EVENT_BURST, window_s: float = BURST_WINDOW_S):
        self.burst, self.window_s = burst, window_s
        self._kinds: dict[str, list] = {}  # kind -> [window start, shown, held]

    def allow(self, kind: str, now: float) -> bool:
        entry = self._kinds.get(kind)
        if entry is None or now - entry[0] >= self.window_s:
            entry = self._kinds[kind] = [now, 0, entry[2] if entry else 0]
        if entry[1] >= self.burst:
            entry[2] += 1
            return False
        entry[1] += 1
        return True

    def overdue(self, now: float) -> list[tuple[str, int]]:
        out = []
        for kind, entry in list(self._kinds.items()):
            if now - entry[0] >= self.window_s:
                del self._kinds[kind]
                if entry[2]:
                    out.append((kind, entry[2]))
        return out


@dataclass
class Scheduler(Audits, LeaseWatch):
    """Leases over a strategy.

    Args:
        strategy: the population and its selection (ask/tell).
        stop: the run's stop condition.
        max_attempts: evaluation attempts before an individual is marked failed.
        pong_timeout_s: silence after which a lease holder is lost.
        lease_life: (factor, min_s, max_s) of an evaluation's life (`lease_life_s`).
        started: the clock reading at the start (wall time for the stop condition).
    """

    strategy: Strategy
    stop: StopCondition
    max_attempts: int = 3
    pong_timeout_s: float = 20.0
    lease_life: tuple[float, float, float] = (20.0, 10.0, 3600.0)
    started: float = 0.0
    elapsed_before: float = 0.0  # wall time of earlier sessions of this run (resume)
    counters: Counter = field(default_factory=Counter)
    leases: dict[int, Lease] = field(default_factory=dict)
    workers: dict[str, WorkerInfo] = field(default_factory=dict)
    events: list[tuple[float, str]] = field(default_factory=list)
    finished: str | None = None
    paused: bool = False
    drained: set[str] = field(default_factory=set)  # hosts whose workers get no new tasks
    registered: set[str] = field(default_factory=set)  # workers whose liveliness token is up
    history: list[ProgressRow] = field(default_factory=list)  # the progress curve (stats.csv rows)
    last_window: tuple[int, ...] | None = None  # the cells of the latest step (a tournament's window)
    recent_events: deque = field(default_factory=lambda: deque(maxlen=RECENT_EVENTS))  # (seq, wall time, text)
    event_count: int = 0
    next_task_id: int = 1
    journal_out: list[Any] = field(default_factory=list)  # records for the journal, in order (see take_journal)
    warnings: set[str] = field(default_factory=set)
    _recent_eval_s: deque = field(default_factory=lambda: deque(maxlen=RECENT_EVALUATIONS))  # events the log says at WARNING (damage found on resume)
    _attempts: Counter = field(default_factory=Counter)
    _unproven: dict[str, set[int]] = field(default_factory=dict)  # individuals a worker lost before any result
    _tried_on: dict[int, set[str]] = field(default_factory=dict)
    _done_tasks: set[int] = field(default_factory=set)
    _revoked: set[int] = field(default_factory=set)
    _held: dict[str, dict[int, None]] = field(default_factory=dict)  # task ids each worker holds, oldest first
    _cap: tuple[float, int] = (float("-inf"), 2)  # (when computed, tasks a worker may hold)
    _tokens: LeaseTokens = field(default_factory=LeaseTokens)
    _bursts: Bursts = field(default_factory=Bursts)
    fitness_bounds: tuple[float, float] | None = None  # what the experiment's fitness can make (`Fitness.bounds`)
    audit: bool = False  # results that would be the best are evaluated again by another worker first
    audit_tolerance: float = 1e-6  # relative: two fitnesses closer than this agree
    untrusted: set[str] = field(default_factory=set)  # workers outvoted by an audit: no more tasks
    held_audits: dict[int, Audit] = field(default_factory=dict)  # individual -> its held result
    last_told: dict[str, Any] | None = None  # the last result or failed record journalled (`records.told`)

    # ---- workers ---------------------------------------------------------------------------

    def register(self, worker: str, now: float) -> None:
        """The worker's liveliness token appeared: it may take leases."""
        self.registered.add(worker)

    def seen(self, worker: str, host: str, now: float) -> WorkerInfo | None:
        """The worker's entry, made on its first message if it is registered (None if it is
        neither registered nor known: a name a client chose gets no entry)."""
        info = self.workers.get(worker)
        if info is None:
            if worker not in self.registered:
                return None
            info = self.workers[worker] = WorkerInfo(worker, host, now, now)
            # Any registered client picks a fresh name at will: held to a few lines a minute.
            self.event(now, f"worker {worker} joined from {host}", kind="worker joined")
        elif info.state in ("lost", "gone"):
            info.state = "idle"
            self.event(now, f"worker {worker} is back")
        info.last_seen = now
        info.host = host
        return info

    def event(self, now: float, text: str, kind: str | None = None) -> None:
        """Records an event (the log, events.log, the dashboards). Events of a ``kind`` that a
        client can make at will (forged reports) are held to a few a minute (`Bursts`)."""
        if kind is not None and not self._bursts.allow(kind, now):
            return
        self.events.append((now, text))
        self.event_count += 1
        self.recent_events.append((self.event_count, time.time(), text))

    def summarise(self, now: float) -> None:
        """Says how many events of each kind whose minute is over were not shown."""
        for kind, held in self._bursts.overdue(now):
            self.event(now, f"{held} more {kind} event(s) in the last {BURST_WINDOW_S:.0f} s not shown")

    # ---- controls (the dashboard's keys, `evofarm control`) ------------------------------

    def pause(self, now: float, paused: bool) -> str:
        if paused != self.paused:
            self.paused = paused
            self.event(now, "dispatch paused" if paused else "dispatch resumed")
        return "paused" if paused else "resumed"

    def drain(self, host: str, now: float, drained: bool) -> str:
        """Stops (or restarts) handing tasks to the workers of one machine; their current tasks finish."""
        if drained and host not in self.drained:
            self.drained.add(host)
            self.event(now, f"machine {host} drained: its workers get no new tasks")
        elif not drained and host in self.drained:
            self.drained.discard(host)
            self.event(now, f"machine {host} undrained")
        return f"{host} {'drained' if drained else 'undrained'}"

    # ---- handing out -----------------------------------------------------------------------

    def request(self, worker: str, host: str, now: float) -> Task | str:
        """A task for ``worker``, or "none" (nothing now), "done" (the run is over) or
        "unregistered" (no liveliness token seen for it: it may yet come, so ask again)."""
        if self.finished:
            return "done"
        if worker not in self.registered:
            return "unregistered"
        info = self.seen(worker, host, now)
        if (self.paused or info.host in self.drained or self._all_needed_out() or info.throttled_until > now
                or worker in self.untrusted):
            return "none"
        audit = self._audit_for(worker)
        if audit is not None:
            ind_id, genome = audit.individual, audit.genome
        elif (ind := self._ask_for(worker)) is not None:
            ind_id, genome = ind.id, ind.genome
        else:
            return "none"
        task = Task(self.next_task_id, ind_id, self._tokens(), genome)
        self.next_task_id += 1
        self.leases[task.task_id] = Lease(task.task_id, ind_id, worker, task.token, now, now, genome=genome,
                                          audit=audit is not None)
        self._held.setdefault(worker, {})[task.task_id] = None
        if info.task_id is None:  # otherwise this one waits behind what it is evaluating
            info.state, info.task_id, info.frame = "evaluating", task.task_id, 0
            self.leases[task.task_id].current_since = now
        self.counters["tasks_issued"] += 1
        return task

    def _all_needed_out(self) -> bool:
        """Every evaluation the stop condition still needs is out: one more would come back after
        the end and be discarded (a run with --max-evaluations ended with a batch or two of them).
        A lease lost meanwhile makes room again."""
        limit = self.stop.evaluations
        return limit is not None and self.strategy.evaluations + len(self.leases) >= limit

    def hold_cap(self, now: float) -> int:
        """Tasks one worker may hold at a time: at least 2 (one evaluated, one on its way), and
        no more than its share of a third of the grid, so that workers asking for batches do
        not leave others without work (with more than about a third of a 7x8 grid out,
        tournaments wait for their windows and tasks run short). Recomputed once a second."""
        when, cap = self._cap
        if now - when >= 1.0 or now < when:
            live = sum(1 for w in self.workers.values() if w.state not in ("lost", "gone") and w.id in self.registered)
            cells = len(self.strategy.cells())
            # 2 while every worker's two fit in half the grid (at most about that many are in
            # flight at once); with more workers, one each: a prefetched task would idle another.
            cap = max(2 if 4 * live <= cells else 1, cells // (3 * max(1, live)))
            self._cap = (now, cap)
        return cap

    def allowance(self, worker: str, now: float) -> int:
        """How many more tasks ``worker`` may take now (see `hold_cap`)."""
        return self.hold_cap(now) - len(self._held.get(worker, ()))

    def _ask_for(self, worker: str):
        """Next individual, skipping retries already tried on this worker while others can take them."""
        live = None  # the other live workers, listed only when a retry comes up (O(workers))
        skipped, chosen = [], None
        while (ind := self.strategy.ask()) is not None:
            tried = self._tried_on.get(ind.id, ())
            if worker in tried and len(skipped) < 64:
                if live is None:
                    live = [w.id for w in self.workers.values()
                            if w.state not in ("lost", "gone") and w.id != worker and w.host not in self.drained]
                if any(w not in tried for w in live):
                    skipped.append(ind)  # another live worker has not tried it yet: leave it for them
                    continue
            chosen = ind
            break
        for ind in reversed(skipped):
            self.strategy.requeue(ind.id)
        return chosen

    # ---- results ---------------------------------------------------------------------------

    def report(self, msg: dict[str, Any], now: float) -> ReportOutcome:
        """Applies a worker's report (already validated as a message)."""
        worker, task_id = msg["worker"], msg["task_id"]
        lease = self.leases.get(task_id)
        if lease is None:
            if task_id in self._done_tasks:
                self.counters["duplicate_results"] += 1
                return ReportOutcome("duplicate")
            if task_id in self._revoked:
                self.counters["late_results"] += 1
                return ReportOutcome("late")
            self.counters["unknown_results"] += 1
            return ReportOutcome("unknown")
        if lease.worker != worker or not secrets.compare_digest(lease.token, msg["lease"]):
            self.counters["forged_results"] += 1
            self.event(now, f"forged report for task {task_id} from {worker} ignored", kind="forged report")
            return ReportOutcome("forged")
        info = self.seen(worker, msg["host"], now)  # only the lease holder's entry: nobody else's changes
        del self.leases[task_id]
        held = self._held[worker]
        del held[task_id]
        self._done_tasks.add(task_id)
        if not held:
            info.state, info.task_id = "idle", None
        elif info.task_id == task_id:  # it evaluates what it holds in the order given: the oldest next
            info.task_id = next(iter(held))  # task ids only grow: the first is the oldest
            info.frame = 0
            self.leases[info.task_id].current_since = now
        if self.finished:
            self.counters["after_finish"] += 1
            return ReportOutcome("finished")  # the run is over: its numbers stay what they were
        outcome = msg["outcome"]
        if lease.audit and outcome != "result":
            return self._vote(lease, float("nan"), None, now) if outcome == "failed" else self._unaudited(lease, "released")
        if outcome == "released":
            self.strategy.requeue(lease.individual)
            self.counters["released"] += 1
            self.event(now, f"worker {worker} handed back task {task_id}")
            return ReportOutcome("released")
        if outcome == "failed":
            self.counters["failed_evaluations"] += 1
            reason = msg.get("reason", "unknown")
            self.event(now, f"evaluation of individual {lease.individual} failed on {worker}: {reason}")
            return self._attempt_failed(lease, reason, now)
        problem = "no fitness" if "fitness" not in msg else wire.result_problem(msg)
        if problem is None and self.fitness_bounds is not None:
            lo, hi = self.fitness_bounds
            if not lo - 1e-9 * abs(lo) <= msg["fitness"] <= hi + 1e-9 * abs(hi):
                # An honest worker makes one only when its simulation blew up: a failed attempt (a
                # genome that always does is marked failed), and never a best.
                self.counters["refused_results"] += 1
                reason = f"fitness {msg['fitness']:.6g} outside what the fitness can make [{lo:.4g}, {hi:.4g}]"
                self.event(now, f"result for individual {lease.individual} from {worker} refused: {reason}",
                           kind="refused result")
                if lease.audit:
                    return self._vote(lease, float("nan"), None, now)
                return self._attempt_failed(lease, reason, now)
        if problem is not None:
            self.counters["invalid_messages"] += 1
            if problem != "no fitness":
                self.counters["refused_results"] += 1
                if self.counters["refused_results"] in (1, 10, 100, 1000, 10_000):  # a flood is a few lines
                    self.event(now, f"result for individual {lease.individual} from {worker} refused: {problem} "
                                    f"({self.counters['refused_results']} so far)")
            if lease.audit:
                return self._unaudited(lease, "unknown")
            self.strategy.requeue(lease.individual)
            return ReportOutcome("unknown")
        info.evaluations += 1
        info.eval_s_total += float(msg.get("eval_s", 0.0))
        if "eval_s" in msg:
            self._recent_eval_s.append(float(msg["eval_s"]))
        fitness = float(msg["fitness"])
        if lease.audit:
            return self._vote(lease, fitness, msg.get("components"), now)
        best = self.best_fitness
        if self.audit and (best is None or fitness > best) and self._auditors({worker}):
            self.held_audits[lease.individual] = Audit(lease.individual, lease.genome, [(worker, fitness, msg.get("components"))], now)
            self.counters["audits"] += 1
            self.event(now, f"result {fitness:.6g} of individual {lease.individual} from {worker} would be the best: "
                            f"held until another worker's evaluation agrees", kind="audit")
            return ReportOutcome("held")
        return self._apply(lease.individual, worker, fitness, msg.get("components"), now)

    def _apply(self, ind: int, worker: str, fitness: float, components: dict[str, Any] | None, now: float) -> ReportOutcome:
        best_before = self.best_fitness
        tell = self.strategy.tell(ind, fitness, components)
        self._journal(records.Result(ind, fitness, components or {}, worker), tell, now)
        if self._attempts[ind]:
            self.event(now, f"individual {ind} evaluated by {worker} after {self._attempts[ind]} lost or failed attempt(s)")
        self._clear_attempts(ind)
        self.counters["results"] += 1
        if tell.new_best and (best_before is None or self.best_fitness > best_before):
            self.event(now, f"new best {self.best_fitness:.4g} (individual {ind}, "
                            f"after {self.strategy.steps} {self.strategy.unit})")
            self._release_below_best(now)
        self.check_stop(now)
        return ReportOutcome("applied", tell, self.finished)

    def _journal(self, record: records.Result | records.Failed, tell: TellOutcome, now: float) -> None:
        """Queues what one tell did: the result, then each step with its offspring (and
        keeps the progress rows and the latest step's cells for the dashboard)."""
        self.history.extend(tell.progress)
        if tell.steps:
            self.last_window = tell.steps[-1].cells
        rec = replace(record, elapsed_s=round(self.elapsed(now), 3)).record()
        if self.last_told is not None:  # each result carries the one before: a flipped byte in one is undone
            rec["p"] = self.last_told
        self.journal_out.append(rec)
        self.last_told = records.told(rec)
        self.journal_out.extend(tell.steps)

    def take_journal(self) -> list[dict[str, Any]]:
        """The records for the journal queued since the last call, in order, as plain data.
        Steps wait in the queue as they are (their offspring may not be made yet: see
        `Breeder.deferring`); they are made, then written, here."""
        self.strategy.breeder.make()
        out = [r if isinstance(r, dict) else r.record() for r in self.journal_out]
        self.journal_out.clear()
        return out

    def check_stop(self, now: float) -> None:
        """Finishes the run if a stop condition is reached (also called when a run resumes)."""
        if self.finished is None:
            reason = self.stop.reason(
                self.strategy.steps, self.strategy.evaluations, self.best_fitness, self.elapsed(now), self.strategy.unit
            )
            if reason:
                self.finish(reason, now)

    def finish(self, reason: str, now: float) -> None:
        if self.finished is None:
            self.finished = reason
            self.event(now, f"run finished: {reason}")

    # ---- reading ---------------------------------------------------------------------------

    @property
    def best_fitness(self) -> float | None:
        best = self.strategy.best
        return None if best is None else best.fitness

    def elapsed(self, now: float) -> float:
        return self.elapsed_before + now - self.started

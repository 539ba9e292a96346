"""Provides the farm server: the scheduler behind Zenoh keys (SPEC 5; README "Protocol").

Keys under ``evofarm/<farm>/``: ``task`` and ``result`` (queryables: workers pull tasks and
report results), ``experiment`` (queryable: the experiment by hash), ``status`` (queryable),
``control`` (queryable: pause, resume, drain, checkpoint, stop with the run's control token),
``state`` (the state feed the server publishes for dashboards, at most every
``feed_interval_s`` and only while someone listens), ``server`` (liveliness token: the farm
exists), ``alive/<worker>`` (workers' liveliness tokens, watched) and ``ping/<worker>`` (the
server pings lease holders there).

Zenoh callbacks only put what arrived on one queue; one thread takes it from there, so the
scheduler and the run directory are touched by one thread only. A task query that finds nothing
to do is held (long poll) until work appears or its wait ends.
"""

from __future__ import annotations

import logging
import queue
import secrets
import socket
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable

import zenoh

from evofarm.common.errors import ValidationError
from evofarm.common.experiment import Experiment
from evofarm.common import keys, versions, wire

from .journal import JournalError
from .run_store import RunStore, encode_checkpoint, individual_record
from .scheduler import BURST_WINDOW_S, Bursts, ReportOutcome, Scheduler, Task

log = logging.getLogger("evofarm.server")


@dataclass(frozen=True)
class ServiceSettings:
    ping_interval_s: float = 2.0
    long_poll_s: float = 5.0
    finish_grace_s: float = 1.0  # keep answering "done" this long after the stop condition
    # Tournaments between checkpoints; None: ten progress rows, 10x the grid's cells (560 on 7x8):
    # a checkpoint's cost grows with the grid, and so does the time between them.
    checkpoint_every: int | None = None
    checkpoint_min_s: float = 5.0  # and at most this often (encoding one costs the one thread 1.3 ms on 7x8, 30-40 on 32x32)
    batch: int = 64  # messages handled per journal fsync, at most
    commit_window_s: float = 0.01  # results wait this long for others to share their fsync (acks only; next tasks go at once)
    feed_interval_s: float = 0.5  # the state feed's period (bounded whatever the number of dashboards)
    feed_events: int = 20  # events carried by each feed message (a dashboard that misses more asks)
    best_interval_s: float = 1.0  # best.json is rewritten at most this often (and at checkpoints)


def take(inbox: queue.SimpleQueue, timeout: float) -> Any:
    """``inbox.get(timeout=timeout)``, safe from a CPython 3.11 bug: a get that finds the queue
    empty and its lock free, and whose deadline passes before it looks again (its thread was
    descheduled meanwhile), waits with no timeout, until the next put (6 and 9 of 20,000 gets
    of 2 µs on a loaded machine, none through this; `tests/benchmarks/simplequeue_probe.py`). A
    get_nowait first leaves the lock taken, so the timed wait is a real one; with one consumer
    nothing frees it in between.

    Raises:
        queue.Empty: nothing came within the timeout.
    """
    try:
        return inbox.get_nowait()
    except queue.Empty:
        return inbox.get(timeout=timeout)


class FarmService:
    """Serves one run over a Zenoh session.

    Args:
        session: an open session (the server's own router, or a client of one).
        farm: the run's name (the key prefix).
        experiment: the run's experiment.
        scheduler: the run's scheduler.
        store: the run directory.
        journal: the run's journal.
        settings: timings.
        control_token: the secret a control message must carry (None: controls refused).
        clock: monotonic seconds (tests may pass another).
    """

    def __init__(self, session: zenoh.Session, farm: str, experiment: Experiment, scheduler: Scheduler,
                 store: RunStore, journal, settings: ServiceSettings = ServiceSettings(),
                 clock: Callable[[], float] = time.monotonic, control_token: str | None = None):
        self.session, self.farm, self.experiment, self.journal = session, farm, experiment, journal
        self.deferred: list[tuple[int, zenoh.Query, dict[str, Any]]] = []  # (journal seq, query, ack) waiting for the disk
        self._last_checkpoint = scheduler.strategy.steps
        self._last_checkpoint_at = clock()
        self._checkpoint_every = settings.checkpoint_every or 10 * len(scheduler.strategy.cells())
        self._journal_at_start = journal.count
        self.scheduler, self.store, self.settings, self.clock = scheduler, store, settings, clock
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.waiting: list[tuple[float, zenoh.Query, dict[str, Any]]] = []
        self.stop_requested = threading.Event()
        self.experiment_toml = experiment.to_toml()
        self.host = socket.gethostname()
        self._entities: list[Any] = []
        self._last_ping = 0.0
        self._last_deadline_check = 0.0
        self._journal_failing: float | None = None  # since when the journal cannot be written
        self._store_said = Bursts()  # run-directory files that could not be written, said a few times a minute
        self._unwritten_events: list[str] = []  # events.log lines waiting for room on the disk
        self._invalid_said = Bursts()  # a flood of invalid messages: a few log lines a minute
        self._pings: list = []  # reply channels of the pings in flight, read on the periodic tick
        self._checkpoint_writer = ThreadPoolExecutor(1, thread_name_prefix="checkpoint")
        self._checkpointing: tuple[int, Future] | None = None  # (steps, its write) not yet landed
        self._events_seen = 0
        self.started_wall = time.time()
        self.control_token = control_token
        self.session_id = secrets.token_hex(4)
        self.stop_reason: str | None = None  # set by a "stop" control
        self._feed = None
        self._last_feed = 0.0
        self._refused: set[str] = set()  # workers refused for their evaluation version (logged once)
        self._best_record: dict[str, Any] | None = None  # a new best not yet in best.json
        self._last_best_write = 0.0

    # ---- Zenoh edges: enqueue only --------------------------------------------------------

    def start(self) -> None:
        s, farm = self.session, self.farm
        self.journal.start_syncing(on_durable=lambda: self.inbox.put(("durable", None)),
                                   window_s=self.settings.commit_window_s)
        for name in keys.QUERYABLES:
            self._entities.append(s.declare_queryable(keys.of(farm, name), lambda q, n=name: self.inbox.put((n, q))))
        # DROP: a feed message lost under load is replaced by the next one.
        self._feed = s.declare_publisher(keys.of(farm, "state"), congestion_control=zenoh.CongestionControl.DROP)
        self._entities.append(self._feed)
        self._entities.append(
            s.liveliness().declare_subscriber(keys.alive(farm), lambda sample: self.inbox.put(("alive", sample)), history=True)
        )
        self._entities.append(s.liveliness().declare_token(keys.server(farm)))
        log.info("farm %s serving %s (%s)", self.farm, self.experiment.source or "experiment", self.experiment.summary())

    def _journal_told(self) -> int:
        """Hands what the scheduler told to the journal; returns the last record's sequence number."""
        out = self.scheduler.take_journal() if self.scheduler.journal_out else None
        return self.journal.extend(out) if out else self.journal.count

    def _make_durable(self, now: float) -> None:
        """Sends the acknowledgements whose records the journal thread has put on disk."""
        self._journal_told()
        if self.deferred:
            durable = self.journal.durable
            still = []
            for seq, query, fields in self.deferred:
                if seq <= durable:
                    self._reply(query, "ack", **fields)
                    query.drop()
                else:
                    still.append((seq, query, fields))
            self.deferred = still
        if (self.scheduler.strategy.steps - self._last_checkpoint >= self._checkpoint_every
                and now - self._last_checkpoint_at >= self.settings.checkpoint_min_s):
            self.checkpoint(now)
        self._checkpoint_landed(now)

    def checkpoint(self, now: float, wait: bool = False) -> str | None:
        """Writes the whole state (after the journal it refers to is on disk): encoded here,
        compressed and written by the checkpoint thread (``wait``: this one waits for it). One
        write at a time, in order. Returns, when waiting, why it was not written (else None)."""
        try:
            self.journal.sync()
        except JournalError as err:  # a checkpoint may only refer to records on disk
            self._last_checkpoint_at = now
            return f"checkpoint not written: the journal cannot be written ({err})"
        s = self.scheduler
        encoded = encode_checkpoint({
            "journal_records": self.journal.count,
            "elapsed_s": round(s.elapsed(now), 3),
            "strategy": s.strategy.state_dict(),
            "counters": dict(s.counters),
        })
        self._checkpoint_landed(now, wait=True)  # the one before, if still being written
        self._checkpointing = (s.strategy.steps,
                               self._checkpoint_writer.submit(self.store.write_encoded_checkpoint, encoded))
        self._last_checkpoint, self._last_checkpoint_at = s.strategy.steps, now
        self._write_best(now)
        return self._checkpoint_landed(now, wait=True) if wait else None

    def _checkpoint_landed(self, now: float, wait: bool = False) -> str | None:
        """Logs the checkpoint being written once it is on disk, or why it is not: nothing is
        lost then (the journal holds the run; a resume replays it onto the older checkpoint),
        so the run goes on and the next checkpoint tries again. Returns the failure, if one."""
        if self._checkpointing is None or not (wait or self._checkpointing[1].done()):
            return None
        steps, future = self._checkpointing
        at = f"{steps} {self.scheduler.strategy.unit}"
        self._checkpointing = None
        problem = None
        try:
            future.result()
        except OSError as err:
            problem = f"checkpoint at {at} not written: {err}"
            self.scheduler.counters["checkpoint_errors"] += 1
            log.error("%s (the journal holds the run)", problem)
        self.scheduler.event(now, problem or f"checkpoint written at {at}")
        self._flush_events()
        return problem

    def close(self) -> None:
        """Makes everything durable, writes a final checkpoint and leaves the key space."""
        now = self.clock()
        self._journal_told()
        try:
            self.journal.sync()
        except JournalError as err:
            log.error("%d journal record(s) could not be written (%s): their results were not acknowledged, so "
                      "their workers still hold them; start the server again on its run directory once the disk "
                      "has room", self.journal.unwritten, err)
        self._make_durable(now)
        appended = self.journal.count - self._journal_at_start
        self.scheduler.event(now, f"journal: {appended} records in {self.journal.syncs} fsyncs this session")
        self.checkpoint(now, wait=True)
        self._checkpoint_writer.shutdown()
        for q in [q for _, q, _ in self.waiting]:
            self._reply(q, "done", reason=self.scheduler.finished or "server stopped")
        self.waiting.clear()
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except Exception:  # already gone with its session
                pass
        self._entities.clear()

    # ---- the one thread --------------------------------------------------------------------

    def serve(self, on_tick: Callable[[], None] | None = None) -> str:
        """Runs until the stop condition (then a short grace period) or `stop_requested`.

        Returns:
            why it ended: the stop condition reached, or "stopped".
        """
        finished_at = None
        while not self.stop_requested.is_set():
            now = self._step()
            if on_tick is not None:
                on_tick()
            if self.scheduler.finished:
                finished_at = finished_at or now
                if now - finished_at >= self.settings.finish_grace_s and self.inbox.empty():
                    return self.scheduler.finished
        return self.stop_reason or self.scheduler.finished or "stopped"

    def _step(self) -> float:
        """Handles what arrived (up to a batch), the periodic work and the acknowledgements."""
        batch = []
        try:
            batch.append(take(self.inbox, 0.05))
            while len(batch) < self.settings.batch:
                batch.append(self.inbox.get_nowait())
        except queue.Empty:
            pass
        now = self.clock()
        for kind, item in batch:
            self._handle(kind, item, now)
        self._periodic(now)
        self._make_durable(now)
        return now

    def serve_while(self, busy: Callable[[], bool], limit_s: float) -> None:
        """Keeps answering while ``busy()`` (local workers handing their tasks back as they stop)."""
        end = time.monotonic() + limit_s
        while busy() and time.monotonic() < end:
            self._step()

    def _handle(self, kind: str, item: Any, now: float) -> None:
        is_query = kind not in ("alive", "pong", "durable")
        keep = False
        try:
            if kind == "durable":  # the journal thread finished an fsync: acks go out below
                pass
            elif kind == "alive":
                self._on_alive(item, now)
            elif kind == "pong":
                self._on_pong(item, now)
            else:
                keep = bool(getattr(self, f"_on_{kind}")(item, now))
        except ValidationError as err:
            self.scheduler.counters["invalid_messages"] += 1
            if self._invalid_said.allow(kind, now):
                log.warning("invalid %s message ignored: %s", kind, err)
            if is_query:
                self._reply(item, "error", error=str(err))
        except Exception:  # a bug, not a message's fault: log it, keep serving
            self.scheduler.counters["handler_errors"] += 1
            log.exception("error while handling a %s message", kind)
        finally:
            if is_query and not keep:
                item.drop()  # finish the query (replied or not)

    def _reply(self, query: zenoh.Query, kind: str, **fields: Any) -> None:
        try:
            # Tasks and acks are the hot path and hold only what the server made: fields checked,
            # nested values not re-walked (the genome is its own, checked when it was made).
            query.reply(query.key_expr, wire.encode(kind, deep=kind not in ("tasks", "ack"), **fields))
        except Exception as err:  # the querier gave up or left: nothing to do
            log.debug("reply to %s failed: %s", query.key_expr, err)

    @staticmethod
    def _payload(query: zenoh.Query) -> bytes | None:
        return None if query.payload is None else query.payload.to_bytes()

    def _tasks_reply(self, tasks: list[Task], now: float) -> dict[str, Any]:
        return {"farm": self.farm, "experiment": self.experiment.hash, "hold": self.scheduler.hold_cap(now), "tasks": [
            {"task_id": t.task_id, "lease": t.token, "individual": t.individual, "genome": t.genome.to_wire()}
            for t in tasks]}

    def _hand_out(self, worker: str, host: str, count: int, now: float) -> list[Task] | str:
        """Up to ``count`` tasks for a worker (as many as are pending now and its share allows),
        or "none", "done" or "unregistered" (its liveliness token not seen)."""
        tasks: list[Task] = []
        if self.journal.error is not None:  # nothing new while results cannot be made durable
            return "none"
        count = min(count, self.scheduler.allowance(worker, now))
        if count <= 0:
            return "done" if self.scheduler.finished else "none"
        while len(tasks) < count:
            answer = self.scheduler.request(worker, host, now)
            if not isinstance(answer, Task):
                return tasks or answer
            tasks.append(answer)
        return tasks

    def _on_task(self, query: zenoh.Query, now: float) -> bool:
        msg = wire.decode(self._payload(query), "get_task")
        count = _count("get_task.count", msg.get("count", 1), 1)
        theirs = msg.get("evaluation")
        if theirs is not None and theirs != versions.EVALUATION:  # tools that do not say (benchmarks) may ask
            self.scheduler.counters["refused_workers"] += 1
            if msg["worker"] not in self._refused and self._invalid_said.allow("refused worker", now):
                if len(self._refused) < 10_000:  # names a client may make up: the memory of them is bounded
                    self._refused.add(msg["worker"])
                log.warning("worker %s (%s) refused: evaluation version %d, this farm's is %d",
                            msg["worker"], msg["host"], theirs, versions.EVALUATION)
            self._reply(query, "error", error=versions.refusal(theirs))
            return False
        answer = self._hand_out(msg["worker"], msg["host"], count, now)
        if isinstance(answer, list):
            self._reply(query, "tasks", **self._tasks_reply(answer, now))
        elif answer == "done":
            self._reply(query, "done", reason=self.scheduler.finished)
        elif answer == "unregistered":
            # "none" at once, not held: held queries are looked at whenever work appears, so a
            # flood of them would cost every result. A worker whose token is still on its way
            # (it declares it just before its first ask) asks again.
            self.scheduler.counters["unregistered_requests"] += 1
            self._reply(query, "none")
        else:
            wait = min(float(msg.get("wait_s", self.settings.long_poll_s)), self.settings.long_poll_s)
            self.waiting.append((now + max(0.0, wait), query, msg))
            return True  # held open: answered when work appears or the wait ends
        return False

    def _on_result(self, query: zenoh.Query, now: float) -> bool:
        msg = wire.decode(self._payload(query), "report")
        wanted = _count("report.next", msg.get("next", 0), 0)
        results = msg["results"]
        for i, result in enumerate(results):  # all checked before any is applied
            if result["outcome"] not in wire.REPORT_OUTCOMES:
                raise ValidationError(f"report.results[{i}].outcome: expected one of {', '.join(wire.REPORT_OUTCOMES)}")
        worker, host = msg["worker"], msg["host"]
        self.scheduler.counters["reports"] += 1
        acks = []
        with self.scheduler.strategy.deferring():  # the report's offspring made in one pass, at the end
            for result in results:
                outcome = self.scheduler.report({**result, "worker": worker, "host": host}, now)
                self._record(outcome, now)
                acks.append({"task_id": result["task_id"], "status": outcome.status})
                if outcome.status == "forged":
                    wanted = 0  # who forges one result gets no work
        if wanted:
            answer = self._hand_out(worker, host, wanted, now)
            if isinstance(answer, list):
                # First reply, at once: the worker starts its next evaluations while the fsync runs.
                self._reply(query, "tasks", **self._tasks_reply(answer, now))
        # Second reply: the acknowledgements, once the journal holding the results is on disk.
        self.deferred.append((self._journal_told(), query, {"acks": acks}))
        self._serve_waiting(now)
        return True

    def _on_experiment(self, query: zenoh.Query, now: float) -> None:
        msg = wire.decode(self._payload(query), "get_experiment")
        if msg["hash"] != self.experiment.hash:
            raise ValidationError(f"no experiment {msg['hash']!r} here (this farm runs {self.experiment.hash})")
        self._reply(query, "experiment", hash=self.experiment.hash, toml=self.experiment_toml)

    def status(self, now: float, events_after: int = 0, workers_from: int = 0) -> dict[str, Any]:
        """The farm's status object (the `status` reply, the state feed, the progress line)."""
        status = self.scheduler.status(now, self.farm, self.experiment.source, events_after, workers_from)
        status["server_session"] = self.session_id  # events are numbered per server session
        status["journal_error"] = self.journal.error  # while set: no work handed out, nothing acknowledged
        return status

    def _on_status(self, query: zenoh.Query, now: float) -> None:
        msg = wire.decode(self._payload(query), "get_status")
        self._reply(query, "status", status=self.status(now, msg.get("events_after", 0), msg.get("workers_from", 0)))

    def _on_control(self, query: zenoh.Query, now: float) -> None:
        msg = wire.decode(self._payload(query), "control")
        action, host = msg["action"], msg.get("host", "")
        if action not in wire.CONTROL_ACTIONS:
            raise ValidationError(f"control.action: {action!r} is not one of {', '.join(wire.CONTROL_ACTIONS)}")
        if self.control_token is None or not secrets.compare_digest(msg["token"].encode(), self.control_token.encode()):
            self.scheduler.counters["refused_controls"] += 1
            if self._invalid_said.allow("refused control", now):
                log.warning("control %r refused: wrong control token", action)
            self._reply(query, "error", error="refused: wrong control token (see the run directory's control.token)")
            return
        if action in ("drain", "undrain") and not host:
            raise ValidationError(f"control.host: {action} needs the machine's host name")
        sched = self.scheduler
        if action in ("pause", "resume"):
            message = sched.pause(now, action == "pause")
        elif action in ("drain", "undrain"):
            message = sched.drain(host, now, action == "drain")
        elif action == "checkpoint":
            self._journal_told()
            message = self.checkpoint(now, wait=True) or f"checkpoint written at {sched.strategy.steps} {sched.strategy.unit}"
        else:
            self.stop_reason = "stopped on request"
            sched.event(now, "stop requested by a control message")
            self.stop_requested.set()
            message = "the server is stopping (checkpoint, then exit)"
        sched.counters["controls"] += 1
        self._reply(query, "control_ok", action=action, message=message)
        self._serve_waiting(now)

    def _on_alive(self, sample: zenoh.Sample, now: float) -> None:
        worker = keys.last(sample.key_expr)
        if len(worker) > wire.MAX_NAME:  # no message could name it: a client's junk token
            self.scheduler.counters["invalid_tokens"] += 1
            return
        if sample.kind == zenoh.SampleKind.DELETE:
            self.scheduler.worker_gone(worker, now)
        else:
            self.scheduler.register(worker, now)
        self._serve_waiting(now)  # leases freed: held queries may have work

    def _on_pong(self, payload: bytes, now: float) -> None:
        msg = wire.decode(payload, "pong")
        self.scheduler.pong(msg["worker"], msg["host"], msg.get("task_id"), msg["frame"], now, msg["proof"])

    # ---- periodic work ---------------------------------------------------------------------

    def _watch_journal(self, now: float) -> None:
        """Says once when the journal stops being writable and once when it writes again."""
        error = self.journal.error
        if (error is None) == (self._journal_failing is None):
            return
        if error is not None:
            self.scheduler.counters["journal_failures"] += 1
            self.scheduler.event(now, f"journal cannot be written: {error}; no work is handed out and no result "
                                      "acknowledged until it can (its records are kept and tried again)")
        else:
            self.scheduler.event(now, f"journal written again after {now - self._journal_failing:.0f} s; work goes on")
        self._journal_failing = None if error is None else now
        self._flush_events()

    def _periodic(self, now: float) -> None:
        self._watch_journal(now)
        if now - self._last_ping >= self.settings.ping_interval_s:
            self._last_ping = now
            self._ping_all(now)
            if self.scheduler.expire(now):
                self._serve_waiting(now)
            self.scheduler.summarise(now)
            for kind, held in self._invalid_said.overdue(now):
                what = kind if kind.startswith("refused") else f"invalid {kind} message"
                log.warning("%d more %s(s) ignored in the last %.0f s", held, what, BURST_WINDOW_S)
        if now - self._last_best_write >= self.settings.best_interval_s:
            self._write_best(now)
        if now - self._last_feed >= self.settings.feed_interval_s:
            self._last_feed = now
            self._publish_state(now)
        if now - self._last_deadline_check >= 0.05:
            self._last_deadline_check = now
            self._read_pongs(now)
            if self.waiting:
                self._serve_waiting(now, deadlines=True)
        self._flush_events()

    def _publish_state(self, now: float) -> None:
        """One feed message, if a dashboard listens (no listener, no cost)."""
        feed = self._feed
        if feed is None or not feed.matching_status.matching:
            return
        after = max(0, self.scheduler.event_count - self.settings.feed_events)
        try:
            feed.put(wire.encode("status", status=self.status(now, after)))
            self.scheduler.counters["feed_messages"] += 1
        except Exception as err:  # the session is closing
            log.debug("state feed put failed: %s", err)

    def _ping_all(self, now: float) -> None:
        """Pings every lease holder. The pongs wait in one channel per ping until `_read_pongs`
        (a callback handler would start a Python thread per ping: ~0.3 ms more CPU each, 8 %
        of a core with 500 workers, measured with zenoh-python 1.10)."""
        self._read_pongs(now)
        for worker, lease in self.scheduler.to_ping().items():
            try:
                self._pings.append(self.session.get(
                    keys.ping(self.farm, worker), zenoh.handlers.FifoChannel(2),
                    payload=wire.encode("ping", farm=self.farm, token=wire.ping_token(lease)),
                    timeout=self.settings.ping_interval_s,
                ))
            except Exception as err:
                log.debug("ping to %s failed: %s", worker, err)

    def _read_pongs(self, now: float) -> None:
        """Handles the pongs that have come; forgets the pings whose query has ended."""
        still = []
        for replies in self._pings:
            try:
                while (reply := replies.try_recv()) is not None:
                    if reply.ok is not None:  # an error reply (timeout) is just a missing pong
                        self._handle("pong", reply.ok.payload.to_bytes(), now)
            except zenoh.ZError:  # the channel is empty and its query over
                continue
            still.append(replies)
        self._pings = still

    def _serve_waiting(self, now: float, deadlines: bool = False) -> None:
        """Answers held task queries: with work while there is some pending, "none" when their wait
        ends (checked on the periodic tick: with hundreds of idle workers a pass per message would
        cost more than the messages)."""
        if not self.waiting:
            return
        sched = self.scheduler
        if not (sched.finished or (sched.strategy.pending and not sched.paused) or deadlines):
            return
        still = []
        for i, (deadline, query, msg) in enumerate(self.waiting):
            if sched.finished:
                answer = "done"
            elif sched.strategy.pending and not sched.paused:
                answer = self._hand_out(msg["worker"], msg["host"], msg.get("count", 1), now)
            elif not deadlines:  # nothing more to hand out: the rest wait as they were
                still.extend(self.waiting[i:])
                break
            else:
                answer = "none"
            if isinstance(answer, list):
                self._reply(query, "tasks", **self._tasks_reply(answer, now))
            elif answer == "done":
                self._reply(query, "done", reason=sched.finished or "")
            elif now >= deadline:
                self._reply(query, "none")
            else:
                still.append((deadline, query, msg))
                continue
            query.drop()
        self.waiting = still

    # ---- the run directory -----------------------------------------------------------------

    def _record(self, outcome: ReportOutcome, now: float) -> None:
        tell = outcome.tell
        if tell is None:
            return
        s = self.scheduler
        for row in tell.progress:  # a row not written is written again by a resume (from the journal)
            self._write("stats.csv", self.store.progress, row, s.elapsed(now))
        if tell.new_best and s.strategy.best is not None:
            self._best_record = individual_record(s.strategy.best, s.strategy.steps, s.strategy.evaluations)
            self._write("bests.jsonl", self.store.new_best, self._best_record)

    def _write(self, what: str, write: Callable[..., Any], *args: Any) -> bool:
        """A run-directory file other than the journal: one that cannot be written (disk full)
        is said a few times a minute and counted; the run goes on (the journal holds it)."""
        try:
            write(*args)
            return True
        except OSError as err:
            self.scheduler.counters["store_errors"] += 1
            if self._store_said.allow(what, time.monotonic()):
                log.error("%s not written: %s (the journal holds the run)", what, err)
            return False

    def _write_best(self, now: float) -> None:
        """best.json, if a new best came since it was written (early in a run bests come in
        bursts: a file replaced and fsynced per new best cost ~8 % of a no-op farm's time)."""
        if self._best_record is not None and self._write("best.json", self.store.best, self._best_record):
            self._best_record = None
        self._last_best_write = now

    def _flush_events(self) -> None:
        events = self.scheduler.events
        texts = [text for _, text in events[self._events_seen:]]
        self._events_seen = len(events)
        for text in texts:
            log.info("%s", text)
        texts = self._unwritten_events + texts
        if texts and not self._write("events.log", self.store.event, *texts):  # one open for them all
            self._unwritten_events = texts[-EVENTS_KEPT:]  # written with the next ones
        else:
            self._unwritten_events = []
        if len(events) > 10_000:  # the log keeps them; memory need not
            del events[: self._events_seen]
            self._events_seen = 0


EVENTS_KEPT = 10_000  # events.log lines kept while the disk is full


def _count(field: str, value: int, least: int) -> int:
    if not least <= value <= wire.MAX_BATCH:
        raise ValidationError(f"{field}: {value} is not between {least} and {wire.MAX_BATCH}")
    return value

"""Provides the farm server: the scheduler behind Zenoh keys (SPEC 5; docs/protocol.md).

Keys under ``evofarm/<farm>/``: ``task`` and ``result`` (queryables: workers pull tasks and
report results), ``experiment`` (queryable: the experiment by hash), ``status`` (queryable),
``control`` (queryable: pause, resume, drain, checkpoint, stop with the run's control token),
``state`` (the state feed the server publishes for dashboards, at most every
``feed_interval_s`` and only while someone listens), ``server`` (liveliness token: the farm
exists), ``alive/<worker>`` (workers' liveliness tokens, watched) and ``ping/<worker>`` (the
server pings lease holders there).

Zenoh callbacks only put what arrived on one queue; one thread takes it from there, so the
scheduler and the run directory are touched by one thread only. A task query that finds nothing
to do is held (long poll) until work appears or its wait ends. The jobs of that thread are in
`endpoints` (tasks, results, experiment, status), `control`, `durable` (acknowledgements,
checkpoints, the run directory), `liveness` (tokens and pings) and `feed` (the state feed).
"""

from __future__ import annotations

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
from evofarm.common import keys, wire

from .control import Control
from .durable import Durable
from .endpoints import Endpoints
from .feed import Feed
from .journal import JournalError
from .liveness import Liveness
from .run_store import RunStore
from .scheduler import BURST_WINDOW_S, Bursts, Scheduler
from .service_log import log

AUDIT_WAIT_S = 60.0  # a held result that no other worker can audit this long counts as reported
STALL_S = 2.0  # a longer gap between two of the loop's steps: the server did not run (SIGSTOP, swap, no CPU)


@dataclass(frozen=True)
class ServiceSettings:
    ping_interval_s: float = 2.0
    long_poll_s: float = 5.0
    finish_grace_s: float = 1.0  # keep answering "done" this long after the stop condition
    # Tournaments between checkpoints; None: ten progress rows, 10x the grid's cells (560 on 7x8):
    # a checkpoint's cost grows with the grid, and so does the time between them.
    checkpoint_every: int | None = None
    checkpoint_min_s: float = 5.0  # and at most this often (encoding one costs the one thread 1.3 ms on 7x8, 30-40 on 32x32)
    checkpoint_max_s: float = 300.0  # and at least this often while steps are made (a server killed often still gets them)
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


class FarmService(Endpoints, Control, Durable, Liveness, Feed):
    """Serves one run over a Zenoh session: here the wiring and the one thread's loop; the query
    endpoints, control, durability, liveness and the state feed each in a module of their own.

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
        self._last_step = clock()  # a longer gap between two steps than STALL_S: the server slept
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
        self._last_step = self.clock()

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
        if now - self._last_step > STALL_S:
            self.scheduler.stalled(now - self._last_step, now)
            log.warning("the server did not run for %.1f s: its leases are given that time", now - self._last_step)
        self._last_step = now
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
        except Exception:  # a bug, not a message's fault: log it (a few times a minute), keep serving
            self.scheduler.counters["handler_errors"] += 1
            if self._invalid_said.allow(f"error {kind}", now):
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

    def _periodic(self, now: float) -> None:
        self._watch_journal(now)
        if now - self._last_ping >= self.settings.ping_interval_s:
            self._last_ping = now
            self._ping_all(now)
            if self.scheduler.expire(now):
                self._serve_waiting(now)
            for outcome in self.scheduler.settle_audits(now, AUDIT_WAIT_S):
                self._record(outcome, now)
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

"""Provides the farm server's durable side: results acknowledged once their journal records are
on disk, checkpoints written on a thread of their own, and the run directory's other files
(stats.csv, best.json, bests.jsonl, events.log), each a designed path when the disk is full.
Part of `service.FarmService`."""

from __future__ import annotations

import time
from typing import Any, Callable

from .journal import JournalError
from .population import individual_record
from .run_store import encode_checkpoint
from .leases import ReportOutcome
from .service_log import log

EVENTS_KEPT = 10_000  # events.log lines kept while the disk is full


class Durable:
    """Acknowledgements, checkpoints and the run directory."""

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
        made, since = self.scheduler.strategy.steps - self._last_checkpoint, now - self._last_checkpoint_at
        if made and (made >= self._checkpoint_every and since >= self.settings.checkpoint_min_s
                     or since >= self.settings.checkpoint_max_s):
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

    def _record(self, outcome: ReportOutcome, now: float) -> None:
        tell = outcome.tell
        if tell is None:
            return
        s = self.scheduler
        for row in tell.progress:  # a row not written is written again by a resume (from the journal)
            self._write("stats.csv", self.store.stats.append, row, s.elapsed(now))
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
        warnings = self.scheduler.warnings
        for text in texts:
            (log.warning if text in warnings else log.info)("%s", text)
        texts = self._unwritten_events + texts
        if texts and not self._write("events.log", self.store.event, *texts):  # one open for them all
            self._unwritten_events = texts[-EVENTS_KEPT:]  # written with the next ones
        else:
            self._unwritten_events = []
        if len(events) > 10_000:  # the log keeps them; memory need not
            del events[: self._events_seen]
            self._events_seen = 0

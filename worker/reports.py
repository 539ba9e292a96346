"""Provides a worker's side of the report protocol: results go to a farm in reports (batches);
a report's first reply carries the next tasks, its second the acknowledgements once the results
are on the server's disk. A report whose query ends unacknowledged is sent again, backing off to
2 s, and given up REPORT_GIVE_UP_S after it was first sent."""

from __future__ import annotations

import logging
import time
from typing import Any, Callable

import zenoh

from evofarm.common import keys, wire
from evofarm.common.errors import ValidationError

log = logging.getLogger("evofarm.worker")

GET_TIMEOUT_S = 10.0  # above the server's longest long poll
REPORT_GIVE_UP_S = 600.0  # a report no server has acknowledged this long after it was first sent is given up
STOP_REPORT_S = 10.0  # a stopping worker waits this long for its last acknowledgements


class Pending:
    """A report (a batch of results) and its query's reply channel (read by the worker's own thread)."""

    def __init__(self, farm: str, done: list[tuple[int, dict[str, Any]]], wanted: int, report: dict[str, Any]):
        self.farm, self.done, self.wanted, self.report = farm, done, wanted, report
        self.next: list[tuple[str, dict[str, Any]]] = []  # (experiment hash, task) sent in return
        self.acked = False
        self.replies = None  # the query's channel while it runs
        self.answered = False  # the next tasks, the acknowledgement, or the end of the query has come
        self.ended = True  # no query in flight
        self.first_sent = time.monotonic()
        self.delay = 0.1  # before it is sent again (doubling to 2 s, see Reports._resend)
        self.next_try = self.first_sent + self.delay


class Reports:
    """The reports a worker has sent and not yet seen acknowledged.

    Args:
        session: the worker's session.
        worker_id, host: who reports.
        on_tasks: called with each `tasks` reply (the worker keeps their leases and its cap).
        on_finished: called with a farm whose server acknowledged a result as after its end.
        ack_log: a file that gets one line per result the server acknowledged as applied.
    """

    def __init__(self, session: zenoh.Session, worker_id: str, host: str, on_tasks: Callable[[dict[str, Any]], None],
                 on_finished: Callable[[str], None], ack_log: str | None = None):
        self.session, self.id, self.host = session, worker_id, host
        self.on_tasks, self.on_finished, self.ack_log = on_tasks, on_finished, ack_log
        self.unacked: list[Pending] = []

    def owing(self, older_than_s: float = 0.0) -> set[str]:
        """Farms with reports unacknowledged for longer than ``older_than_s``."""
        now = time.monotonic()
        return {q.farm for q in self.unacked if now - q.first_sent > older_than_s}

    def send(self, farm: str, done: list[tuple[int, dict[str, Any]]], want: int) -> Pending:
        """Sends results (and asks for ``want`` tasks in return); the tasks arrive on the returned report."""
        pending = Pending(farm, done, want, {"worker": self.id, "host": self.host,
                                             "results": [r for _, r in done], "next": want})
        self.unacked.append(pending)
        self._send(pending)
        return pending

    def _send(self, pending: Pending) -> None:
        """Sends a report without waiting. Its replies wait in the query's channel until `take`
        reads them on this thread: a channel costs ~0.4 ms less CPU per report than a callback
        handler, which starts a thread per query (measured, zenoh-python 1.10)."""
        payload = wire.encode("report", **pending.report)
        pending.answered = pending.ended = False
        try:
            pending.replies = self.session.get(
                keys.of(pending.farm, "result"), zenoh.handlers.FifoChannel(4), payload=payload,
                timeout=GET_TIMEOUT_S, consolidation=zenoh.ConsolidationMode.NONE)
        except Exception as err:
            log.debug("report failed to send: %s", err)
            pending.replies, pending.answered, pending.ended = None, True, True

    def poll(self) -> None:
        """Reads, without waiting, whatever replies have arrived for the reports in flight."""
        for pending in list(self.unacked):
            self.take(pending)

    def take(self, pending: Pending, until: str = "now") -> None:
        """Handles a report's replies: those there ("now"), or waits until the next tasks or the
        acknowledgement have come ("answered"), or until the query has ended ("ended")."""
        while not pending.ended:
            if until == "answered" and pending.answered:
                return
            try:
                reply = pending.replies.try_recv() if until == "now" else pending.replies.recv()
            except Exception:  # the channel is closed: the query is over
                pending.replies, pending.answered, pending.ended = None, True, True
                return
            if reply is None:
                return
            self._on_reply(pending, reply)

    def _on_reply(self, pending: Pending, reply: zenoh.Reply) -> None:
        if reply.ok is None:
            return  # an error reply (timeout): the end of the query follows
        try:
            msg = wire.decode(reply.ok.payload.to_bytes(), ("tasks", "ack", "error"))
        except ValidationError as err:
            log.warning("worker %s: invalid reply to a report ignored: %s", self.id, err)
            return
        if msg["type"] == "tasks":
            pending.next = [(msg["experiment"], t) for t in msg["tasks"]]
            self.on_tasks(msg)
        elif msg["type"] == "ack":
            self._acked(pending, msg["acks"])
        else:
            log.warning("worker %s: server refused a report: %s", self.id, msg["error"])
            self._acked(pending, [])  # retrying the same bytes cannot help
        pending.answered = True

    def _acked(self, pending: Pending, acks: list[dict[str, Any]]) -> None:
        if pending in self.unacked:
            self.unacked.remove(pending)
        pending.acked = True
        individuals = {r["task_id"]: (ind, r) for ind, r in pending.done}
        lines, after_end = [], 0
        for ack in acks:
            status, task_id = ack["status"], ack["task_id"]
            if status == "finished":  # the usual end of a run: results that came after it, said once
                self.on_finished(pending.farm)
                after_end += 1
            elif status == "applied" and self.ack_log and task_id in individuals:
                ind, result = individuals[task_id]
                lines.append(f"{pending.farm} {ind} {result['fitness']!r}\n")
            elif status not in ("applied", "failed", "retry", "released"):
                log.info("worker %s: task %d acknowledged as %s", self.id, task_id, status)
        if after_end:
            log.info("worker %s: %d result(s) came after farm %s finished (not applied)", self.id, after_end, pending.farm)
        if lines:
            with open(self.ack_log, "a") as f:  # short lines in one append: whole lines across processes
                f.write("".join(lines))

    def settle(self, farm: str | None = None, wait_s: float | None = None, stopping: bool = False) -> None:
        """Waits until every report (of ``farm``, or all) is acknowledged, re-sending those whose
        query ended without one, for ``wait_s`` at most (by default STOP_REPORT_S). When
        ``stopping``, what is left then is given up; otherwise it stays, and `retry` sends it
        again while the worker serves other farms."""
        deadline = time.monotonic() + (STOP_REPORT_S if wait_s is None else wait_s)
        while True:
            self._give_up_old()
            waiting = [q for q in self.unacked if farm is None or q.farm == farm]
            if not waiting:
                return
            if time.monotonic() > deadline:
                if stopping:
                    for q in waiting:
                        self._give_up(q)
                return
            for q in waiting:
                self.take(q, until="ended")  # let a query in flight end (ack, or no answer)
                if not q.acked and q in self.unacked:
                    time.sleep(q.delay)  # the server is away: back off before asking again
                    self._resend(q)

    def retry(self) -> None:
        """Without waiting: reads the replies that came, sends again each report whose query
        ended without an acknowledgement once its backoff is over, gives up the oldest."""
        self.poll()
        self._give_up_old()
        now = time.monotonic()
        for q in list(self.unacked):
            if q.ended and not q.acked and now >= q.next_try:
                self._resend(q)

    def _resend(self, q: Pending) -> None:
        q.delay = min(q.delay * 2, 2.0)
        q.next_try = time.monotonic() + q.delay
        q.report["next"] = 0
        self._send(q)

    def _give_up_old(self) -> None:
        now = time.monotonic()
        for q in [q for q in self.unacked if now - q.first_sent > REPORT_GIVE_UP_S]:
            self._give_up(q)

    def _give_up(self, q: Pending) -> None:
        log.warning("worker %s: gave up reporting task(s) %s", self.id, ", ".join(str(r["task_id"]) for r in q.report["results"]))
        self.unacked.remove(q)

"""Provides the farm server's query endpoints: task requests (held as long polls when there is
nothing to do), reports, the experiment and the status. Part of `service.FarmService`: its one
thread calls them with what Zenoh queued, and they use its scheduler, journal and replies."""

from __future__ import annotations

from typing import Any

import zenoh

from evofarm.common import versions, wire
from evofarm.common.errors import ValidationError

from .leases import Task
from .status_view import farm_status
from .service_log import log


class Endpoints:
    """The queries workers and other clients send."""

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
        with self.scheduler.strategy.breeder.deferring():  # the report's offspring made in one pass, at the end
            for result in results:
                outcome = self.scheduler.report({**result, "worker": worker, "host": host}, now)
                self._record(outcome, now)
                acks.append({"task_id": result["task_id"], "status": outcome.status})
                if outcome.status == "forged":
                    wanted = 0  # who forges one result gets no work
        if wanted:
            # Workers waiting with nothing in hand come first: the reporter asks for its next
            # tasks while it still has one to evaluate, and with more workers than the grid has
            # individuals in flight, its prefetch would leave them idle.
            self._serve_waiting(now)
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
        status = farm_status(self.scheduler, now, self.farm, self.experiment.source, events_after, workers_from)
        status["server_session"] = self.session_id  # events are numbered per server session
        status["journal_error"] = self.journal.error  # while set: no work handed out, nothing acknowledged
        return status

    def _on_status(self, query: zenoh.Query, now: float) -> None:
        msg = wire.decode(self._payload(query), "get_status")
        if msg.get("workers_from", 0) < 0 or msg.get("events_after", 0) < 0:
            raise ValidationError("get_status: workers_from and events_after count from 0")
        self._reply(query, "status", status=self.status(now, msg.get("events_after", 0), msg.get("workers_from", 0)))

    def _serve_waiting(self, now: float, deadlines: bool = False) -> None:
        """Answers held task queries: with work while there is some pending, "none" when their wait
        ends (checked on the periodic tick: with hundreds of idle workers a pass per message would
        cost more than the messages)."""
        if not self.waiting:
            return
        sched = self.scheduler
        if not (sched.finished or (sched.strategy.line.waiting and not sched.paused) or deadlines):
            return
        still = []
        shared = len(self.waiting) > 1  # one task each while several wait: a batch to one would idle the others
        for i, (deadline, query, msg) in enumerate(self.waiting):
            if sched.finished:
                answer = "done"
            elif sched.strategy.line.waiting and not sched.paused:
                answer = self._hand_out(msg["worker"], msg["host"], 1 if shared else msg.get("count", 1), now)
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


def _count(field: str, value: int, least: int) -> int:
    if not least <= value <= wire.MAX_BATCH:
        raise ValidationError(f"{field}: {value} is not between {least} and {wire.MAX_BATCH}")
    return value

"""Provides the worker loop: pull a task, evaluate it, report it, over Zenoh.

A worker serves one farm (``--farm``) or every farm it finds on the router (each server holds a
liveliness token ``evofarm/<farm>/server``), taking tasks from them in turn. It fetches each
experiment once by hash and keeps one evaluator per experiment (`experiments`). While it simulates, its ping
queryable (``evofarm/*/ping/<worker>``) answers the server with the task and frame reached.
Results go back in batches of about BATCH_S of evaluation (the report protocol: `reports`). On
SIGTERM or Ctrl-C the results made are sent and the tasks held (the current one included) are
handed back ("released"), so they are requeued at once.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from collections import deque
from typing import Any, Callable

import zenoh

from evofarm.common import keys, versions, wire
from evofarm.common.errors import ValidationError

from .experiments import Experiments, UnloadableExperiment
from .reports import GET_TIMEOUT_S, STOP_REPORT_S, Pending, Reports

log = logging.getLogger("evofarm.worker")

SETTLE_S = 3.0  # at the end of a turn a worker waits this long for a farm's acknowledgements; it re-sends the rest in the background
# A farm that answers no task query within its long poll and this is skipped for a while (not
# shorter: a server that answers later hands out tasks nobody receives, stranded until the pong
# timeout); a farm whose server comes back (its token again) is asked at once.
TASK_ANSWER_S = 8.0
AWAY_FIRST_S, AWAY_MAX_S = 30.0, 300.0  # how long: doubling from the first to the most
FARM_GONE_S = 15.0  # with --once, a farm gone from the router this long counts as over (or never seen: given up)
FARM_MISSING_S = 3.0  # no farm to serve this long after the start is said, once
FARM_TURN_S = 2.0  # serving several farms, a worker takes tasks from one for this long, then the next
BATCH_S = 0.1  # a report carries about this much evaluation time (see batch_size)
MAX_RESULTS = 16  # results per report, at most (the wire allows wire.MAX_BATCH)
LEASES_KEPT = 1024  # lease tokens a worker answers pings for (it holds a few at a time)


class Interrupted(Exception):
    """The worker was asked to stop in the middle of an evaluation."""


class Worker:
    """One worker process's loop.

    Args:
        session: an open client session.
        worker_id: unique on the router (the spawner makes host-pid-index ids).
        farm: serve only this farm; None serves every farm found.
        once: exit when the farm(s) served report they are done.
    """

    def __init__(self, session: zenoh.Session, worker_id: str, farm: str | None = None, once: bool = False,
                 ack_log: str | None = None, prefetch: int = 1, batch_s: float = BATCH_S, heartbeat: Any = None):
        self.session, self.id, self.only_farm, self.once = session, worker_id, farm, once
        # Shared with the spawner (a ctypes value): 0 between evaluations, a count that grows with
        # every frame during one; the spawner kills a process whose count stops (a stuck simulation).
        self.heartbeat = heartbeat
        self._beats = 0
        self.prefetch = prefetch  # tasks held ahead of the one being evaluated
        self.host = socket.gethostname()
        self.stopping = False
        self.current: tuple[str, int] | None = None  # (farm, task id) being evaluated
        self.frame = 0
        self.done_farms: set[str] = set()
        self.seen_farms: set[str] = set()
        self.refused_farms: set[str] = set()  # farms of another evaluation version, or whose experiment does not load here
        self.farm_last_seen: dict[str, float] = {}
        self.experiments = Experiments(self._query)
        self.tokens: dict[str, Any] = {}
        self.evaluations = 0
        self.reports = Reports(session, worker_id, self.host, self._on_tasks, self.done_farms.add, ack_log)
        self.batch_s = batch_s  # evaluation time a report carries, about
        self._eval_s: float | None = None  # recent evaluation time (a moving average)
        self._cap = MAX_RESULTS + prefetch  # tasks the server lets this worker hold (it says so with each batch)
        self._turn = 0
        self._away: dict[str, tuple[float, float]] = {}  # farm -> (skipped until, for how long) after a query went unanswered
        self._proofs: dict[str, str] = {}  # ping token -> pong proof, of the leases held lately
        # With --farm, only that farm's keys (an access-control list may allow no others).
        self._pinger = session.declare_queryable(keys.ping(farm or "*", worker_id), self._on_ping)
        # The farms on the router, kept by their servers' liveliness tokens (a PUT when one comes or
        # is back after a router restart, a DELETE when it goes), so that a worker busy with one
        # farm still sees others arrive and its own vanish.
        self.present: set[str] = set()
        self._presence = session.liveliness().declare_subscriber(
            keys.server(farm or "*"), self._on_presence, history=True)

    # ---- liveness --------------------------------------------------------------------------

    def _on_ping(self, query: zenoh.Query) -> None:
        """Runs on a Zenoh thread while the main thread simulates: reply at once, nothing else.
        Only a ping that carries the token of a lease this worker holds gets a pong (with that
        lease's proof): nobody else learns the worker's host and task by asking."""
        try:
            farm = keys.farm_of(query.key_expr)
            proof = self._proofs.get(wire.decode(query.payload.to_bytes() if query.payload else None, "ping")["token"])
            if proof is None:
                return
            current = self.current
            fields: dict[str, Any] = {"worker": self.id, "host": self.host, "frame": self.frame, "farm": farm,
                                      "proof": proof}
            if current is not None and current[0] == farm:
                fields["task_id"] = current[1]
            query.reply(query.key_expr, wire.encode("pong", **fields))
        except Exception as err:
            log.debug("pong failed: %s", err)
        finally:
            query.drop()

    def _holding(self, tasks: list[dict[str, Any]]) -> None:
        """Keeps what answering pings for these tasks' leases takes (the last LEASES_KEPT)."""
        for task in tasks:
            self._proofs[wire.ping_token(task["lease"])] = wire.pong_proof(task["lease"])
        while len(self._proofs) > LEASES_KEPT:
            del self._proofs[next(iter(self._proofs))]

    def _on_tasks(self, msg: dict[str, Any]) -> None:
        """A report's reply brought tasks: their leases are answered for, the server's cap kept."""
        self._holding(msg["tasks"])
        self._cap = msg.get("hold", self._cap)

    def _on_presence(self, sample: zenoh.Sample) -> None:
        """Runs on a Zenoh thread: a farm's server came or went."""
        farm = keys.farm_of(sample.key_expr)
        if sample.kind == zenoh.SampleKind.PUT:
            self.present.add(farm)
            self._away.pop(farm, None)  # a server (re)started: ask it again at once
        else:
            self.present.discard(farm)

    def _join(self, farm: str) -> None:
        if farm not in self.tokens:
            self.tokens[farm] = self.session.liveliness().declare_token(keys.alive(farm, self.id))

    def close(self) -> None:
        for token in self.tokens.values():
            token.undeclare()
        self._pinger.undeclare()
        self._presence.undeclare()
        self.experiments.close()

    # ---- discovery -------------------------------------------------------------------------

    def farms(self) -> list[str]:
        """Farms to serve now, in the order to visit them."""
        present = set(self.present)  # a copy: the Zenoh thread changes it
        found = sorted(present) if not self.only_farm else [self.only_farm] if self.only_farm in present else []
        now = time.monotonic()
        self.farm_last_seen.update((f, now) for f in found)
        for farm in found:
            if farm not in self.seen_farms:  # the line that says this process has found work
                log.info("worker %s: serving farm %s", self.id, farm)
                self.seen_farms.add(farm)
        return [f for f in found if f not in self.done_farms and f not in self.refused_farms]

    def _all_done(self) -> bool:
        """Every farm seen has said it is done, or has been gone from the router for a while."""
        now = time.monotonic()
        owed = self.reports.owing()  # a farm whose server is away still gets its results
        return bool(self.seen_farms) and all(
            f in self.done_farms or f in self.refused_farms
            or (now - self.farm_last_seen.get(f, now) > FARM_GONE_S and f not in owed)
            for f in self.seen_farms
        )

    def _servable(self, farms: list[str]) -> list[str]:
        """Of ``farms``, those to ask for tasks now: not one that left a task query unanswered
        lately (`_away`), nor one that owes acknowledgements for longer than SETTLE_S (its server is
        away; its reports are sent again meanwhile, and it is served again once it answers)."""
        now = time.monotonic()
        owing = self.reports.owing(SETTLE_S)
        return [f for f in farms if f not in owing and self._away.get(f, (0.0, 0.0))[0] <= now]

    # ---- the loop --------------------------------------------------------------------------

    def run(self, registered: Callable[[], None] | None = None) -> int:
        """Serves until stopped (or, with ``once``, until its farms are done). Returns an exit status."""
        if registered is not None:
            registered()
        idle_since = started = time.monotonic()
        said_missing = False
        while not self.stopping:
            present = self.farms()
            if not self.seen_farms and time.monotonic() - started > FARM_MISSING_S:
                what = f"farm {self.only_farm} is not" if self.only_farm else "no farm is"
                if self.once and self.only_farm and time.monotonic() - started > FARM_GONE_S:
                    log.warning("worker %s: %s on the router after %.0f s: giving up (--once)", self.id, what, FARM_GONE_S)
                    return 0
                if not said_missing:
                    log.warning("worker %s: %s on the router yet: waiting for it%s", self.id, what,
                                f" (with --once, {FARM_GONE_S:.0f} s)" if self.once and self.only_farm else "")
                    said_missing = True
            self.reports.retry()
            farms = self._servable(present)
            if self.once and self._all_done():
                self.reports.settle(wait_s=STOP_REPORT_S, stopping=self.stopping)
                log.info("worker %s: nothing left to serve (finished: %s; refused for their evaluation version: %s), "
                         "exiting", self.id, ", ".join(sorted(self.done_farms)) or "none",
                         ", ".join(sorted(self.refused_farms)) or "none")
                return 0
            if not farms:
                time.sleep(0.5)
                continue
            worked = False
            start = self._turn % len(farms)
            self._turn += 1
            for farm in farms[start:] + farms[:start]:
                if self.stopping:
                    break
                wait = 5.0 if len(present) == 1 else 0.25  # several farms: do not sit on one
                answer = self._get_task(farm, wait)
                if answer is None:
                    continue
                if answer["type"] == "tasks":
                    turn_s = None if len(present) == 1 else FARM_TURN_S
                    if turn_s is not None and len(farms) == 1:
                        # Every other farm is skipped (it left a query unanswered): no turns to
                        # share until the first of them may be asked again (a turn's end drains
                        # the batch in hand, a third of the rate at 2 s turns).
                        now = time.monotonic()
                        skipped = [self._away.get(f, (0.0, 0.0))[0] - now for f in present if f != farm]
                        if skipped and min(skipped) > 0:
                            turn_s = max(FARM_TURN_S, min(skipped))
                    self._work(farm, answer, turn_s, set(present))
                    worked = True
                elif answer["type"] == "done":
                    log.info("worker %s: farm %s is done (%s)", self.id, farm, answer["reason"])
                    self.done_farms.add(farm)
            if not worked and time.monotonic() - idle_since > 1.0:
                time.sleep(0.05)
            if worked:
                idle_since = time.monotonic()
        self.reports.settle(stopping=self.stopping)
        return 0

    def _query(self, key: str, payload: bytes, timeout: float = GET_TIMEOUT_S,
               errors: bool = False) -> dict[str, Any] | None:
        """One query, one decoded reply; None when nothing came back, or an error (unless
        ``errors``: then the error message itself)."""
        try:
            replies = list(self.session.get(key, payload=payload, timeout=timeout))
        except Exception as err:
            log.debug("query %s failed: %s", key, err)
            return None
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                msg = wire.decode(reply.ok.payload.to_bytes())
            except ValidationError as err:
                log.warning("worker %s: invalid reply on %s ignored: %s", self.id, key, err)
                continue
            if msg["type"] == "error":
                if errors:
                    return msg
                log.warning("worker %s: server refused a message on %s: %s", self.id, key, msg["error"])
                return None
            return msg
        return None

    def _get_task(self, farm: str, wait: float) -> dict[str, Any] | None:
        self._join(farm)
        payload = wire.encode("get_task", worker=self.id, host=self.host, wait_s=wait, count=self._hold(),
                              evaluation=versions.EVALUATION)
        answer = self._query(keys.of(farm, "task"), payload, timeout=wait + TASK_ANSWER_S, errors=True)
        if answer is None:
            self._unanswered(farm)
            return None
        self._away.pop(farm, None)
        if answer["type"] == "error" and versions.is_refusal(answer["error"]):
            log.error("worker %s: not serving farm %s: %s", self.id, farm, answer["error"])
            self.refused_farms.add(farm)  # once: its version will not change while it runs
            return None
        if answer["type"] not in ("tasks", "none", "done"):
            return None
        return answer

    def _unanswered(self, farm: str) -> None:
        """A farm's task query got no answer: it is not asked again for a while, twice as long
        each time in a row (a dead server, or one that never answers, holds no fleet)."""
        until, delay = self._away.get(farm, (0.0, AWAY_FIRST_S / 2))
        delay = min(AWAY_MAX_S, delay * 2)
        self._away[farm] = (time.monotonic() + delay, delay)
        log.info("worker %s: farm %s answered no task query within %.0f s: not asked for %.0f s",
                 self.id, farm, TASK_ANSWER_S, delay)

    def _batch(self) -> int:
        return min(batch_size(self._eval_s, self.batch_s), max(1, self._cap - self.prefetch))

    def _hold(self) -> int:
        """Tasks to hold: a batch, and `prefetch` more to evaluate while the next ones come
        (no more than the server's cap, its share of the grid for this worker)."""
        return min(self._batch() + self.prefetch, self._cap)

    def _work(self, farm: str, first: dict[str, Any], turn_s: float | None = None,
              farms: set[str] | None = None) -> None:
        """Evaluates tasks of one farm while the server keeps sending them (with several farms
        to serve, for ``turn_s``: then it asks for no more and finishes what it holds). The turn
        ends too when the farms on the router are no longer ``farms`` (one came, or this one went).

        Results go back in batches (`_batch`); each report asks for as many tasks as keep
        `_hold()` in hand, so while the worker evaluates what it holds the next ones are on
        their way and it never waits for a round trip.
        """
        turn_ends = None if turn_s is None else time.monotonic() + turn_s
        self._cap = first.get("hold", self._cap)
        self._holding(first["tasks"])
        ready = deque((first["experiment"], t) for t in first["tasks"])
        done: list[tuple[int, dict[str, Any]]] = []  # (individual, result) not yet sent
        waiting: list[Pending] = []  # reports whose tasks have not come yet
        owed = 0  # tasks asked for in those reports
        while not self.stopping:
            self.reports.poll()
            for p in [p for p in waiting if p.answered]:
                waiting.remove(p)
                owed -= p.wanted
                ready.extend(p.next)
            if ready and len(done) < self._batch():
                done.append(self._evaluate(farm, *ready.popleft()))
                continue
            if done and (len(done) >= self._batch() or not waiting):  # full, or no more tasks coming: report
                over = (self.stopping or (turn_ends is not None and time.monotonic() > turn_ends)
                        or (farms is not None and set(self.farms()) != farms) or farm in self.refused_farms)
                want = 0 if over else max(0, self._hold() - len(ready) - owed)
                pending = self.reports.send(farm, done, want)
                done = []
                if want:
                    waiting.append(pending)
                    owed += want
                continue
            if not waiting:
                break  # the farm had nothing more: back to asking
            self.reports.take(waiting[0], until="answered")  # tasks are coming: they fill the batch
        # Stopping: results made are sent; tasks held or still coming are handed back.
        if done:
            self.reports.send(farm, done, 0)
        for p in waiting:
            self.reports.take(p, until="answered")
            ready.extend(p.next)
        if ready:
            self.reports.send(farm, [(t["individual"], {"task_id": t["task_id"], "lease": t["lease"], "outcome": "released"})
                                for _, t in ready], 0)
        self.reports.settle(farm, wait_s=None if self.stopping else SETTLE_S, stopping=self.stopping)

    def _evaluate(self, farm: str, experiment: str, task: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        """Evaluates one task: (its individual, its result for the report)."""
        result: dict[str, Any] = {"task_id": task["task_id"], "lease": task["lease"]}
        self.current, self.frame = (farm, task["task_id"]), 0
        t0 = time.perf_counter()
        try:
            exp = self.experiments.get(farm, experiment)
            self._beat()  # from here on the spawner watches for progress (building an evaluator loads a model)
            genome = exp.template().from_wire(task["genome"])
            outcome = self.experiments.evaluator(exp).evaluate(genome.values, progress=self._progress)
            eval_s = time.perf_counter() - t0
            result.update(outcome="result", fitness=outcome.fitness, components=_plain(outcome.to_dict()), eval_s=eval_s)
            self._eval_s = eval_s if self._eval_s is None else 0.8 * self._eval_s + 0.2 * eval_s
            self.evaluations += 1
        except Interrupted:
            result.update(outcome="released")
        except UnloadableExperiment as err:
            # Not the genome's fault: failing its tasks would fail every individual of the farm.
            if farm not in self.refused_farms:
                log.error("worker %s: not serving farm %s: its experiment does not load with this evofarm (%s)",
                          self.id, farm, err)
                self.refused_farms.add(farm)
            result.update(outcome="released")
        except Exception as err:  # a genome that breaks the simulation is a designed path
            reason = f"{type(err).__name__}: {err}"[:500]
            log.warning("worker %s: task %d failed: %s", self.id, task["task_id"], reason)
            result.update(outcome="failed", reason=reason)
        finally:
            self.current = None
            if self.heartbeat is not None:
                self.heartbeat.value = 0
        return task["individual"], result

    def _progress(self, frame: int) -> None:
        self.frame = frame
        self._beat()
        if self.stopping:
            raise Interrupted()

    def _beat(self) -> None:
        if self.heartbeat is not None:
            self._beats += 1
            self.heartbeat.value = self._beats


def batch_size(eval_s: float | None, batch_s: float = BATCH_S) -> int:
    """Results per report: about ``batch_s`` of evaluation, at most MAX_RESULTS. Long evaluations
    go one per report; short ones share a message, whose cost on both sides is most of a
    no-op round trip. Before the first evaluation (``eval_s`` None) one."""
    if eval_s is None:
        return 1
    return max(1, min(MAX_RESULTS, int(batch_s / max(eval_s, 1e-6))))


def _plain(d: dict[str, Any]) -> dict[str, Any]:
    """Components as msgpack-able plain data (numpy scalars become Python numbers)."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _plain(v)
        elif isinstance(v, list):
            out[k] = [_plain(x) if isinstance(x, dict) else x for x in v]
        elif hasattr(v, "item"):
            out[k] = v.item()
        else:
            out[k] = v
    return out


def worker_id(index: int) -> str:
    return f"{socket.gethostname()}-{os.getpid()}-{index}"

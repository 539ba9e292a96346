"""Provides the scheduler's watch on its leases: pongs keep them alive; a silent holder, a closed
session or an evaluation that outlives its lease's life revokes them; each loss or failure counts
as an attempt of the individual, up to `max_attempts`. A part of `Scheduler` (its leases and
workers); the server's pings and liveliness tokens that feed it are `liveness.Liveness`."""

from __future__ import annotations

from evofarm.common.wire import pong_proof

from . import records
from .leases import Lease, ReportOutcome

THROTTLE_FIRST_S, THROTTLE_MAX_S = 30.0, 3600.0  # no tasks after an overrun: 30 s, doubling
WORKER_EXPIRE_S = 60.0  # a worker holding nothing and not heard of this long leaves the status


class LeaseWatch:
    """The lease-keeping steps of `Scheduler`: pongs, expiry, revocation, attempts."""

    def pong(self, worker: str, host: str, task_id: int | None, frame: int, now: float, proof: str) -> None:
        """A worker answered a ping: every lease it holds is alive (a worker may hold a task
        ahead of the one it evaluates); the frame is that of ``task_id``. A pong counts only with
        the proof of one of its leases (`wire.pong_proof`): another client's pong is ignored."""
        held = self._held.get(worker)
        if not held or not any(pong_proof(self.leases[t].token) == proof for t in held):
            self.counters["ignored_pongs"] += 1
            return
        info = self.seen(worker, host, now)
        info.last_pong = now
        for held in self._held.get(worker, ()):
            lease = self.leases[held]
            lease.last_pong, lease.ponged = now, True
            if held == task_id:
                lease.frame = info.frame = frame
                info.task_id = task_id

    def to_ping(self) -> dict[str, str]:
        """Every lease holder, with the token of its oldest lease (the ping proves it comes
        from the server that issued the lease: see `wire.ping_token`)."""
        return {worker: self.leases[next(iter(held))].token for worker, held in self._held.items() if held}

    def expire(self, now: float) -> list[Lease]:
        """Revokes leases whose holder has been silent too long; returns them. Forgets workers
        that hold nothing and have not been heard of for `WORKER_EXPIRE_S` (gone, or names that
        only ever sent a report), so the status lists the fleet of now, not every name ever sent."""
        lost = [lease for lease in self.leases.values() if now - lease.last_pong > self.pong_timeout_s]
        for lease in lost:
            self._revoke(lease, now, f"no pong for {now - lease.last_pong:.0f} s")
        life = self.lease_life_s()
        overran = [lease for lease in self.leases.values()
                   if lease.current_since is not None and now - lease.current_since > life]
        for lease in overran:
            lost += self._overran(lease, life, now)
        for worker, info in list(self.workers.items()):
            if not self._held.get(worker) and now - max(info.last_seen, info.last_pong or info.last_seen) > WORKER_EXPIRE_S:
                del self.workers[worker]
                self._held.pop(worker, None)
                self._unproven.pop(worker, None)
        return lost

    def stalled(self, gap_s: float, now: float) -> None:
        """The server did not run for ``gap_s`` (stopped, swapped out, starved of CPU): its workers'
        pongs and reports for that time wait unread in its queues, so the time is not counted
        against them: every lease's silence and evaluation clocks move on by the gap."""
        for lease in self.leases.values():
            lease.last_pong += gap_s
            if lease.current_since is not None:
                lease.current_since += gap_s
        for info in self.workers.values():
            info.last_seen += gap_s
            if info.last_pong is not None:
                info.last_pong += gap_s
        self.counters["server_stalls"] += 1
        self.event(now, f"the server did not run for {gap_s:.1f} s (stopped, or starved of CPU): that time is not "
                        f"counted against the {len(self.leases)} lease(s) it holds", kind="stall")

    def lease_life_s(self) -> float:
        """How long one evaluation may take: ``factor`` times the 95th percentile of the farm's
        recent evaluation times, within [min_s, max_s] (before any result: factor times min_s): a
        worker that answers every ping and never reports (a slowloris) holds its tasks no longer."""
        factor, least, most = self.lease_life
        recent = sorted(self._recent_eval_s)
        if not recent:
            return min(most, factor * least)
        return min(most, max(least, factor * recent[int(0.95 * (len(recent) - 1))]))

    def _overran(self, lease: Lease, life: float, now: float) -> list[Lease]:
        """A worker's evaluation outlived its life: every lease it holds is revoked, and it gets no
        task for a while, twice as long each time (a worker whose leases keep expiring is throttled)."""
        worker = lease.worker
        info = self.workers.get(worker)
        held = [self.leases[t] for t in self._held.get(worker, ()) if t in self.leases]
        if info is not None:
            info.overruns += 1
            info.throttled_until = now + min(THROTTLE_MAX_S, THROTTLE_FIRST_S * 2 ** (info.overruns - 1))
        self.counters["overrun_leases"] += len(held)
        self.event(now, f"worker {worker} evaluated task {lease.task_id} for {now - lease.current_since:.0f} s "
                        f"(the farm's evaluations: under {life:.1f} s); its {len(held)} task(s) handed on, no new "
                        f"ones for {(info.throttled_until - now) if info else 0:.0f} s", kind="lease overran")
        for one in held:
            self._revoke(one, now, f"evaluation overran {life:.1f} s")
        return held

    def worker_gone(self, worker: str, now: float) -> None:
        """The worker's session closed (its liveliness token went away)."""
        self.registered.discard(worker)
        info = self.workers.get(worker)
        for task_id in list(self._held.get(worker, ())):
            self._revoke(self.leases[task_id], now, "its session closed", session_closed=True)
        if info is not None and info.state != "lost":
            info.state = "gone"
            info.task_id = None

    def _revoke(self, lease: Lease, now: float, why: str, session_closed: bool = False) -> None:
        del self.leases[lease.task_id]
        del self._held[lease.worker][lease.task_id]
        self._revoked.add(lease.task_id)
        info = self.workers.get(lease.worker)
        if info is not None and info.state != "untrusted":
            info.state, info.task_id = "lost", None
        self.counters["lost_leases"] += 1
        if lease.audit:
            self._unaudited(lease, "lost")
            return
        self.event(now, f"worker {lease.worker} lost ({why}); individual {lease.individual} requeued",
                   kind=None if lease.ponged else "unconfirmed lease lost")
        # A loss is an attempt when the worker answered a ping on the lease (or its session closed
        # mid-evaluation) and it has returned results, or it lost this individual before: a client
        # that evaluates nothing (a token declared and dropped at once, a fresh name each time)
        # fails no individual, and one that never returns a result tries each individual once
        # while others can (a genome that kills its only worker still ends, a death later).
        confirmed = lease.ponged or session_closed
        unproven = self._unproven.setdefault(lease.worker, set()) if info is not None and not info.evaluations else None
        if confirmed and (unproven is None or lease.individual in unproven):
            self._attempt_failed(lease, f"worker lost: {why}", now)
            return
        self.counters["unconfirmed_losses"] += 1
        self.strategy.requeue(lease.individual)
        if confirmed:
            unproven.add(lease.individual)
            self._tried_on.setdefault(lease.individual, set()).add(lease.worker)  # others get it first

    def _attempt_failed(self, lease: Lease, reason: str, now: float) -> ReportOutcome:
        failed = self._count_attempt(lease.individual, lease.worker, reason, now)
        if failed is not None:
            return failed
        self.strategy.requeue(lease.individual)
        self.counters["retries"] += 1
        return ReportOutcome("retry")

    def _count_attempt(self, ind: int, worker: str, reason: str, now: float) -> ReportOutcome | None:
        """One more attempt of an individual; after ``max_attempts`` it is marked failed (the
        outcome), else None."""
        self._attempts[ind] += 1
        self._tried_on.setdefault(ind, set()).add(worker)
        if self._attempts[ind] < self.max_attempts:
            return None
        tell = self.strategy.tell_failed(ind, reason)
        self._journal(records.Failed(ind, reason), tell, now)
        self._clear_attempts(ind)
        self.counters["marked_failed"] += 1
        self.event(now, f"individual {ind} marked failed after {self.max_attempts} attempts ({reason})")
        self.check_stop(now)
        return ReportOutcome("failed", tell, self.finished)

    def _clear_attempts(self, ind: int) -> None:
        self._attempts.pop(ind, None)
        self._tried_on.pop(ind, None)

"""Provides the scheduler's audits (`farm.audit`): a result that would be the run's best is held
until another worker's evaluation agrees with it; two votes that agree decide, and a worker
outvoted is untrusted. A part of `Scheduler` (its leases, workers and strategy)."""

from __future__ import annotations

import math
from typing import Any

from .leases import Audit, Lease, ReportOutcome


class Audits:
    """The audit steps of `Scheduler` (held results in ``held_audits``)."""

    def _auditors(self, voters: set[str]) -> bool:
        """Whether a live worker that is not among ``voters`` (nor untrusted) could audit."""
        return any(w.id not in voters and w.id in self.registered and w.state not in ("lost", "gone", "untrusted")
                   for w in self.workers.values())

    def _audit_for(self, worker: str) -> Audit | None:
        """A held result that ``worker`` has not evaluated, to evaluate again (the oldest first)."""
        for audit in self.held_audits.values():
            if not audit.leased and all(v[0] != worker for v in audit.votes):
                audit.leased = True
                return audit
        return None

    def _agree(self, a: float, b: float) -> bool:
        return math.isclose(a, b, rel_tol=self.audit_tolerance, abs_tol=1e-12)

    def _vote(self, lease: Lease, fitness: float, components: dict[str, Any] | None, now: float) -> ReportOutcome:
        """An audit's evaluation came back (NaN: it failed). Two votes that agree decide: that
        result counts, under the first worker that gave it, and whoever voted otherwise is
        untrusted; three that all differ send the individual back to be evaluated afresh."""
        audit = self.held_audits.get(lease.individual)
        self.counters["audit_evaluations"] += 1
        if audit is None:  # settled meanwhile
            return ReportOutcome("audited")
        audit.leased = False
        audit.votes.append((lease.worker, fitness, components))
        agreed = next((v for i, v in enumerate(audit.votes) for w in audit.votes[i + 1:] if self._agree(v[1], w[1])), None)
        if agreed is not None:
            del self.held_audits[lease.individual]
            self.counters["audits_agreed"] += 1
            for worker, value, _ in audit.votes:
                if not self._agree(value, agreed[1]):
                    self._distrust(worker, lease.individual, value, agreed[1], now)
            outcome = self._apply(lease.individual, agreed[0], agreed[1], agreed[2], now)
            return ReportOutcome("audited", outcome.tell, outcome.finished)
        if len(audit.votes) >= 3:
            del self.held_audits[lease.individual]
            self.counters["audits_unsettled"] += 1
            self.strategy.requeue(lease.individual)
            self.event(now, f"individual {lease.individual}: three evaluations disagree "
                            f"({', '.join(f'{v[1]:.6g}' for v in audit.votes)}); evaluated afresh", kind="audit")
        else:
            self.counters["audit_disagreements"] += 1
            self.event(now, f"individual {lease.individual}: {lease.worker} found {fitness:.6g} where "
                            f"{audit.votes[0][0]} reported {audit.votes[0][1]:.6g}; a third worker decides", kind="audit")
        return ReportOutcome("audited")

    def _release_below_best(self, now: float) -> None:
        """Held results that can no longer be the best count as they are (they were held while
        the best was lower, or none: early in a run)."""
        best = self.best_fitness
        for audit in [a for a in self.held_audits.values() if not a.leased and a.votes and a.votes[0][1] <= best]:
            del self.held_audits[audit.individual]
            self.counters["audits_released"] += 1
            worker, fitness, components = audit.votes[0]
            self._apply(audit.individual, worker, fitness, components, now)

    def _unaudited(self, lease: Lease, outcome: str) -> ReportOutcome:
        """An audit's lease ended without a vote: the held result waits for another auditor."""
        audit = self.held_audits.get(lease.individual)
        if audit is not None:
            audit.leased = False
        return ReportOutcome(outcome)

    def _distrust(self, worker: str, ind: int, value: float, agreed: float, now: float) -> None:
        """An audit outvoted ``worker``: it gets no more tasks, what it holds is handed on, and its
        votes in other audits are struck out."""
        if worker in self.untrusted:
            return
        self.untrusted.add(worker)
        self.counters["untrusted_workers"] += 1
        info = self.workers.get(worker)
        for task_id in list(self._held.get(worker, ())):  # handed on, no attempt counted against them
            lease = self.leases.pop(task_id)
            del self._held[worker][task_id]
            self._revoked.add(task_id)
            if lease.audit:
                self._unaudited(lease, "lost")
            else:
                self.strategy.requeue(lease.individual)
        if info is not None:
            info.state, info.task_id = "untrusted", None
        for other in list(self.held_audits.values()):
            other.votes = [v for v in other.votes if v[0] != worker]
            if not other.votes and not other.leased:
                del self.held_audits[other.individual]
                self.strategy.requeue(other.individual)
        self.event(now, f"worker {worker} reported {value:.6g} for individual {ind} where two evaluations found "
                        f"{agreed:.6g}: untrusted, it gets no more tasks")

    def settle_audits(self, now: float, wait_s: float) -> list[ReportOutcome]:
        """Held results that no other worker could audit for ``wait_s`` count as they are (a farm
        whose other workers left); their outcomes."""
        out = []
        for audit in [a for a in self.held_audits.values() if not a.leased and now - a.since > wait_s]:
            if self._auditors({v[0] for v in audit.votes}):
                continue
            del self.held_audits[audit.individual]
            self.counters["unaudited"] += 1
            worker, fitness, components = audit.votes[0]
            self.event(now, f"individual {audit.individual}: no other worker to audit its result for {wait_s:.0f} s; "
                            f"it counts as {worker} reported it")
            out.append(self._apply(audit.individual, worker, fitness, components, now))
        return out

"""Provides what the scheduler hands out and keeps: leases and their tokens, tasks, the workers
table's entries, held audits, and the outcome of a report."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

from .selection import TellOutcome


class LeaseTokens:
    """Lease tokens: 8 random bytes each, as hex, from the system's CSPRNG read 4 KB at a time
    (`secrets.token_hex` makes a system call per token: 1 % of a no-op farm's server)."""

    def __init__(self):
        self._bytes, self._at = b"", 0

    def __call__(self) -> str:
        if self._at >= len(self._bytes):
            self._bytes, self._at = os.urandom(4096), 0
        self._at += 8
        return self._bytes[self._at - 8:self._at].hex()


@dataclass
class Lease:
    task_id: int
    individual: int
    worker: str
    token: str
    issued: float
    last_pong: float
    frame: int = 0
    ponged: bool = False  # its holder has answered a ping since it was issued
    current_since: float | None = None  # when its holder began evaluating it (its earlier ones done)
    genome: Any = None  # what it evaluates (an audit evaluates it again)
    audit: bool = False  # a second opinion on a held result (`Audit`)


@dataclass
class Audit:
    """A result that would be the run's best, held until another worker's evaluation agrees with
    it: each vote (worker, fitness, components); two that agree decide, a worker whose vote
    disagrees with them is untrusted."""

    individual: int
    genome: Any
    votes: list[tuple[str, float, dict[str, Any] | None]]
    since: float
    leased: bool = False


@dataclass
class WorkerInfo:
    id: str
    host: str
    first_seen: float
    last_seen: float
    last_pong: float | None = None
    state: str = "idle"  # idle, evaluating, lost, gone, untrusted
    evaluations: int = 0
    eval_s_total: float = 0.0
    task_id: int | None = None
    frame: int = 0
    overruns: int = 0  # times its evaluation outlived the lease's life (`Scheduler.lease_life_s`)
    throttled_until: float = 0.0  # no tasks for it before this

    @property
    def mean_eval_s(self) -> float | None:
        return self.eval_s_total / self.evaluations if self.evaluations else None


@dataclass
class Task:
    task_id: int
    individual: int
    token: str
    genome: Any  # a Genome


@dataclass
class ReportOutcome:
    status: str  # applied, failed, retry, released, late, duplicate, forged, unknown, held, audited
    tell: TellOutcome | None = None
    finished: str | None = None

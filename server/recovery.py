"""Provides the rebuilding of a run's state from its checkpoint and journal (SPEC 6).

The strategy is deterministic given its seed and the sequence of results, so replaying the
journal's results onto the newest good checkpoint (or onto the seeded initial population)
gives back exactly the population the dead server had. Every step (tournament) the replay makes is
compared with the journaled one (same number and fields, same offspring ids and genomes): a mismatch means
the journal does not belong to this run and stops the resume with a clear error.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

from evofarm.common.errors import EvofarmError

from . import records
from .selection import ProgressRow, Strategy


class RecoveryError(EvofarmError):
    """The journal and the checkpoint cannot be made into one consistent run."""


@dataclass
class Replayed:
    results: int = 0
    steps: int = 0
    elapsed_s: float = 0.0
    epoch: int = 0
    progress: list[ProgressRow] = field(default_factory=list)
    unjournaled: list = field(default_factory=list)  # steps made again that the journal lacks
    lost: int = 0  # damaged records passed over (`records.Lost`)


def replay(strategy: Strategy, journal: list[dict[str, Any]], start: int = 0) -> Replayed:
    """Applies journal records ``journal[start:]`` to ``strategy``; returns what was replayed.

    Raises:
        RecoveryError: a record does not fit the population it is applied to.
    """
    out = Replayed()
    expected = deque()
    for n, rec in enumerate(journal):
        kind = records.kind(rec)
        if kind == records.RunStart.KIND:
            out.epoch = max(out.epoch, records.RunStart.read(rec).epoch)
        if n < start:
            continue
        out.elapsed_s = max(out.elapsed_s, records.elapsed(rec))
        try:
            if kind == records.Result.KIND:
                r = records.Result.read(rec)
                told = strategy.tell(r.individual, r.fitness, r.details)
            elif kind == records.Failed.KIND:
                f = records.Failed.read(rec)
                told = strategy.tell_failed(f.individual, f.reason)
            elif kind == strategy.step_kind:
                _check_step(expected, rec, n)
                out.steps += 1
                continue
            elif kind == records.Lost.KIND:
                # A damaged record. Between a result and its steps it was one of those steps (they
                # are written together): made again, it cannot be checked. Anything else lost is
                # found out by what follows: a lost result's later steps do not replay the same.
                if expected:
                    expected.popleft()
                    out.steps += 1
                out.lost += 1
                continue
            else:
                continue
        except (KeyError, ValueError) as err:
            raise RecoveryError(f"journal record {n} ({kind}) does not fit the population: {err}") from None
        out.results += 1
        expected.extend(told.steps)
        out.progress.extend(told.progress)
    # A torn tail can keep a result and lose its steps: the replay made them again; the caller
    # journals them so that the next resume finds them.
    out.unjournaled = list(expected)
    out.steps += len(expected)
    return out


def _check_step(expected: deque, rec: dict[str, Any], n: int) -> None:
    if not expected:
        raise RecoveryError(f"journal record {n}: {rec.get('k')} {rec.get('n')} that no result caused")
    if not expected.popleft().matches(rec):
        raise RecoveryError(
            f"journal record {n}: {rec.get('k')} {rec.get('n')} does not replay the same (another run's journal?)")

"""Provides the journal's record schema (docs/run-directory.md): every kind of record, made and
read here (a strategy's steps are its own: `selection.Step.record`).

Records are msgpack maps whose ``k`` names the kind. Their keys are short: a run writes one
record per result. The schema is version `SCHEMA`; journals of every earlier evofarm read the
same (version 1 has always been these fields; genomes in steps were lists of floats before
they were bytes, and both are read).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

SCHEMA = 1


@dataclass(frozen=True)
class RunStart:
    """A server session started on the run: ``epoch`` 0 for the first, then one more per resume."""

    epoch: int
    elapsed_s: float  # the run's wall time before this session
    evaluation: int | None  # the evaluation version of this session (None: not recorded)
    farm: str | None  # the farm's name (None: not recorded; it was the directory's name)
    seed: int | None = None  # the first session's

    KIND = "run"

    def record(self) -> dict[str, Any]:
        out = {"k": self.KIND, "epoch": self.epoch, "t": self.elapsed_s, "evaluation": self.evaluation, "farm": self.farm}
        if self.seed is not None:
            out["seed"] = self.seed
        return out

    @classmethod
    def read(cls, rec: dict[str, Any]) -> RunStart:
        farm = rec.get("farm")
        return cls(int(rec.get("epoch", 0)), float(rec.get("t", 0.0)), rec.get("evaluation"),
                   farm if isinstance(farm, str) else None, rec.get("seed"))


@dataclass(frozen=True)
class Result:
    """An accepted result: the individual's fitness, its components and who evaluated it."""

    individual: int
    fitness: float
    details: dict[str, Any] = field(default_factory=dict)
    worker: str = ""
    elapsed_s: float = 0.0

    KIND = "result"

    def record(self) -> dict[str, Any]:
        return {"k": self.KIND, "i": self.individual, "f": self.fitness, "d": self.details, "w": self.worker,
                "t": self.elapsed_s}

    @classmethod
    def read(cls, rec: dict[str, Any]) -> Result:
        return cls(int(rec["i"]), float(rec["f"]), rec.get("d") or {}, str(rec.get("w", "")), float(rec.get("t", 0.0)))


@dataclass(frozen=True)
class Failed:
    """An individual marked failed after its attempts, with the last reason."""

    individual: int
    reason: str
    elapsed_s: float = 0.0

    KIND = "failed"

    def record(self) -> dict[str, Any]:
        return {"k": self.KIND, "i": self.individual, "r": self.reason, "t": self.elapsed_s}

    @classmethod
    def read(cls, rec: dict[str, Any]) -> Failed:
        return cls(int(rec["i"]), str(rec.get("r", "failed")), float(rec.get("t", 0.0)))


@dataclass(frozen=True)
class Lost:
    """Where a damaged record was in the journal (``bytes`` of it unreadable): it holds the place
    of the record it was, so that the records after it keep their numbers (checkpoints count them)."""

    bytes: int

    KIND = "lost"

    def record(self) -> dict[str, Any]:
        return {"k": self.KIND, "b": self.bytes}

    @classmethod
    def read(cls, rec: dict[str, Any]) -> Lost:
        return cls(int(rec.get("b", 0)))


KINDS = {k.KIND: k for k in (RunStart, Result, Failed, Lost)}


def kind(rec: dict[str, Any]) -> str | None:
    return rec.get("k")


def elapsed(rec: dict[str, Any]) -> float:
    """The run's wall time when the record was written (0 where it says none)."""
    return float(rec.get("t", 0.0))


def read(rec: dict[str, Any]) -> RunStart | Result | Failed | Lost | None:
    """A record of a kind this module knows, typed (None for a strategy's steps)."""
    known = KINDS.get(kind(rec))
    return None if known is None else known.read(rec)


TOLD = (Result.KIND, Failed.KIND)  # the records that tell the strategy something


def told(rec: dict[str, Any]) -> dict[str, Any]:
    """A result or failed record as the next one carries it (``p``): itself without its own ``p``."""
    return {k: v for k, v in rec.items() if k != "p"}


def restore_lost(recs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The records with each `Lost` one that was a result or a failed record made again from the
    copy the next such record carries (``p``); a lost step or session record stays `Lost` (a replay
    makes steps again)."""
    out = list(recs)
    for j, rec in enumerate(out):
        if kind(rec) != Lost.KIND:
            continue
        before = next((told(r) for r in reversed(out[:j]) if kind(r) in TOLD), None)
        after = next((r for r in out[j + 1:] if kind(r) in TOLD or kind(r) == Lost.KIND), None)
        if after is not None and kind(after) in TOLD and isinstance(after.get("p"), dict) and after["p"] != before:
            out[j] = dict(after["p"])
    return out


def runs(records: list[dict[str, Any]]) -> list[RunStart]:
    """The sessions of a run, in order."""
    return [RunStart.read(r) for r in records if kind(r) == RunStart.KIND]

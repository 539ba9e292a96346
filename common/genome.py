"""Provides the genome: a flat string of loci (seed 002, section 3.2.2).

Each locus has a value, a minimum, a maximum and a mutable flag, stored as four numpy arrays.
A genome knows nothing of what it encodes; a controller layout interprets it. Serialised
genomes carry their values and the identity of their layout (a hash of the controller
description), never Python objects: the bounds and flags come from the layout on the other side.
"""

from __future__ import annotations

import base64
import hashlib
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ValidationError


WIRE_DTYPE = np.dtype("<f8")  # genome values on the wire and in the journal: little-endian whatever the machine


def pack_values(values: np.ndarray) -> bytes:
    """Genome values as bytes (msgpack carries them without a Python float per locus)."""
    return np.asarray(values, dtype=np.float64).astype(WIRE_DTYPE, copy=False).tobytes()


def values_text(values: np.ndarray) -> str:
    """Genome values as base64 text of `pack_values` bytes: JSON files (checkpoints) keep them
    exact, and JSON writes them in a seventeenth of the time it takes for the floats one by one."""
    return base64.b64encode(pack_values(values)).decode("ascii")


def unpack_values(raw: bytes | str | list[float]) -> np.ndarray:
    """Genome values from `pack_values` bytes, `values_text` text, or a list (files, and
    journals and checkpoints written before values were bytes); a new array, unchecked."""
    if isinstance(raw, str):
        raw = base64.b64decode(raw, validate=True)
    if isinstance(raw, bytes):
        return np.frombuffer(raw, dtype=WIRE_DTYPE).astype(np.float64)
    return np.asarray(raw, dtype=np.float64)


def plain(data: dict[str, Any]) -> dict[str, Any]:
    """A section's fields as plain data: tuples as lists (as TOML and JSON give them back)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in data.items()}


def layout_id(description: dict[str, Any]) -> str:
    """Returns a short, stable hash of a controller description (plain data)."""
    text = json.dumps(description, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True, eq=False)
class Genome:
    """A string of loci with bounds and mutable flags.

    Attributes:
        values: float64 array of locus values.
        lo: float64 array of minima.
        hi: float64 array of maxima.
        mutable: bool array; immutable loci are never changed by a mutator.
        layout: identity of the layout that gave the bounds (see `layout_id`).
    """

    values: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    mutable: np.ndarray
    layout: str

    def __post_init__(self) -> None:
        n = len(self.values)
        if not len(self.lo) == len(self.hi) == len(self.mutable) == n:  # one test: a genome is made per child
            raise ValueError(f"genome values have {n} loci, lo {len(self.lo)}, hi {len(self.hi)}, "
                             f"mutable {len(self.mutable)}")

    def __len__(self) -> int:
        return len(self.values)

    def with_values(self, values: np.ndarray) -> Genome:
        """Returns a genome of the same layout with other values."""
        return Genome(np.asarray(values, dtype=np.float64), self.lo, self.hi, self.mutable, self.layout)

    def to_wire(self) -> dict[str, Any]:
        """Returns the form tasks carry: the layout id and the values as little-endian float64
        bytes (msgpack packs and unpacks them without a Python float per locus)."""
        return {"layout": self.layout, "values": pack_values(self.values)}

    def to_plain(self) -> dict[str, Any]:
        """Returns the form files hold (JSON): the layout id and the values as a list of floats."""
        return {"layout": self.layout, "values": self.values.tolist()}

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Genome)
            and self.layout == other.layout
            and np.array_equal(self.values, other.values)
            and np.array_equal(self.lo, other.lo)
            and np.array_equal(self.hi, other.hi)
            and np.array_equal(self.mutable, other.mutable)
        )

    __hash__ = None  # mutable numpy content: not hashable


@dataclass(frozen=True)
class GenomeTemplate:
    """The loci bounds and flags of one layout; makes, checks and decodes genomes' values."""

    lo: np.ndarray
    hi: np.ndarray
    mutable: np.ndarray
    layout: str
    start: np.ndarray | None = None  # a controller's own genome (a hand-set gait), if it has one

    def __len__(self) -> int:
        return len(self.lo)

    def random(self, rng: np.random.Generator) -> Genome:
        """Returns a genome whose mutable loci are uniform in their range.

        Immutable loci start at the middle of their range (their value is the layout's).
        """
        values = (self.lo + self.hi) / 2.0
        draw = rng.uniform(self.lo, self.hi)
        values = np.where(self.mutable, draw, values)
        return self.make(values)

    def around(self, rng: np.random.Generator, spread: float) -> Genome:
        """Returns the start genome with each mutable locus moved by a Gaussian of ``spread``
        times its range, clipped to the range (a first population drawn around a fitted or
        hand-set genome, `evolution.init = "around"`)."""
        if self.start is None:
            raise ValueError("this controller has no start genome")
        moved = self.start + spread * (self.hi - self.lo) * rng.standard_normal(len(self))
        return self.make(np.where(self.mutable, np.clip(moved, self.lo, self.hi), self.start))

    def make(self, values: np.ndarray) -> Genome:
        return Genome(np.asarray(values, dtype=np.float64).copy(), self.lo, self.hi, self.mutable, self.layout)

    def from_wire(self, data: Any) -> Genome:
        """Checks received genome data (`Genome.to_wire` or `Genome.to_plain`) against this
        layout and returns the genome.

        Raises:
            ValidationError: not a map with ``layout`` and ``values``; another layout; wrong
                number of loci; a value that is not a finite number; a value out of bounds.
        """
        if not isinstance(data, dict) or "layout" not in data or "values" not in data:
            raise ValidationError("genome must be a map with 'layout' and 'values'")
        if data["layout"] != self.layout:
            raise ValidationError(f"genome layout {data['layout']!r} is not this experiment's {self.layout!r}")
        raw = data["values"]
        if isinstance(raw, bytes):
            if len(raw) != 8 * len(self):
                raise ValidationError(f"genome has {len(raw)} bytes of values, the layout has {len(self)} loci of 8")
            values = unpack_values(raw)  # a copy: the genome owns it
        elif isinstance(raw, (list, tuple)):
            if len(raw) != len(self):
                raise ValidationError(f"genome has {len(raw)} loci, the layout has {len(self)}")
            if not set(map(type, raw)) <= {float, int}:  # one C-level pass; bool is not int's type here
                raise ValidationError("genome values must all be numbers")
            values = np.asarray(raw, dtype=np.float64)
        else:
            raise ValidationError("genome values must be a list of numbers or float64 bytes")
        inside = (values >= self.lo) & (values <= self.hi)  # NaN is never inside
        if inside.all():
            return Genome(values, self.lo, self.hi, self.mutable, self.layout)
        finite = np.isfinite(values)
        if not finite.all():
            bad = int(np.flatnonzero(~finite)[0])
            raise ValidationError(f"genome locus {bad} is not finite ({values[bad]!r})")
        bad = int(np.flatnonzero(~inside)[0])
        raise ValidationError(f"genome locus {bad} = {values[bad]!r} is outside [{self.lo[bad]}, {self.hi[bad]}]")

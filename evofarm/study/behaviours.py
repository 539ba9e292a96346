"""Provides behaviours: named predicates on a replayed individual (its result and gait), and
when a run first shows one, from its history of new bests.

Seed 002's "walks" is the default: an oscillating gait with locomotion, no fall, and at least
1 m from the start within the evaluation (20 s)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from evofarm.common import fitness as fit
from evofarm.common.errors import ConfigError


@dataclass(frozen=True)
class Behaviour:
    """What a replayed individual must show; each condition is checked only when set."""

    name: str
    oscillating: bool = False
    locomotion: bool = False
    no_fall: bool = False
    min_distance_m: float = 0.0
    min_up_s: float = 0.0  # seconds before the evaluation ended (or a fall ended it)

    @classmethod
    def from_table(cls, name: str, table: Any, source: str = "") -> Behaviour:
        if not isinstance(table, dict):
            raise ConfigError(f"behaviours.{name}", table, "a table of conditions", source)
        flags, amounts = {"oscillating", "locomotion", "no_fall"}, {"min_distance_m": "metres", "min_up_s": "seconds"}
        for key, value in table.items():
            if key in flags and not isinstance(value, bool):
                raise ConfigError(f"behaviours.{name}.{key}", value, "true or false", source)
            if key in amounts and (isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0):
                raise ConfigError(f"behaviours.{name}.{key}", value, f"{amounts[key]} >= 0", source)
            if key not in flags | set(amounts):
                raise ConfigError(f"behaviours.{name}.{key}", value,
                                  "oscillating, locomotion, no_fall, min_distance_m or min_up_s", source)
        return cls(name, **{k: (float(v) if k in amounts else v) for k, v in table.items()})

    def shown_by(self, reason: str, gait: Any) -> bool:
        """Whether an evaluation ended for ``reason`` with this gait analysis shows it."""
        return ((not self.oscillating or gait.oscillating) and (not self.locomotion or gait.locomotion)
                and (not self.no_fall or fit.FELL not in reason) and gait.distance_m >= self.min_distance_m
                and gait.duration_s >= self.min_up_s - 1e-9)


WALKS = Behaviour("walks", oscillating=True, locomotion=True, no_fall=True, min_distance_m=1.0)

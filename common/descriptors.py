"""Provides behaviour descriptors: a short vector that says how an evaluation moved, reported next
to its fitness (quality diversity keeps the best individual of each kind of behaviour; the
`map-elites` strategy files them in an archive by it).

A descriptor reads the same `fitness.Record` a fitness reads and returns one value per
dimension, each inside the range its `dims` give (clipped there, so an archive never drops a
result for a value at the edge). An experiment names its descriptors in ``evolution.descriptors``;
the worker computes them, the result carries them as its ``descriptors`` component. Plug-ins add
their own to `DESCRIPTORS`. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, Sequence

import numpy as np

from . import plugins
from .fitness import Record


@dataclass(frozen=True)
class Dim:
    """One dimension of a descriptor: its name and the range its values are clipped to."""

    name: str
    lo: float
    hi: float


@dataclass(frozen=True)
class Setting:
    """What a descriptor's dimensions depend on: the robot's feet (touch sensors or contacts, in
    order) and the evaluation's length."""

    feet: tuple[str, ...]
    duration_s: float


class Descriptor(Protocol):
    reads_contacts: bool  # the evaluation must record the feet's contacts (`Record.touch`)

    def dims(self, setting: Setting) -> list[Dim]: ...

    def __call__(self, record: Record) -> list[float]: ...


class DutyFactor:
    """Per foot, the fraction of the frames run in which it touched the ground (Cully et al. 2015)."""

    reads_contacts = True

    def dims(self, setting: Setting) -> list[Dim]:
        if not setting.feet:
            raise ValueError("duty-factor needs a robot whose feet report their contacts")
        return [Dim(f"duty_{foot}", 0.0, 1.0) for foot in setting.feet]

    def __call__(self, record: Record) -> list[float]:
        if record.touch is None:
            raise ValueError("duty-factor needs the feet's contacts")
        down = np.asarray(record.touch, dtype=np.float64)[1:] > 0.5  # frame 0 is the start, before any step
        return [float(v) for v in down.mean(axis=0)] if len(down) else [1.0] * down.shape[1]


class TorsoHeight:
    """The mean and the lowest height of the torso origin over the evaluation, each a fraction of
    its height at the start."""

    reads_contacts = False

    def dims(self, setting: Setting) -> list[Dim]:
        return [Dim("height_mean", 0.0, 1.5), Dim("height_min", 0.0, 1.5)]

    def __call__(self, record: Record) -> list[float]:
        z = np.asarray(record.positions, dtype=np.float64)[:, 2]
        return [float(z.mean() / z[0]), float(z.min() / z[0])]


class StepFrequency:
    """The driven servos' dominant frequency (Hz): one over the period `gait.analyse` finds in the
    most periodic driven servo, 0 when none oscillates (a fall before 6 s included)."""

    reads_contacts = False
    top_hz = 4.0  # the gait analysis' shortest period is 0.25 s

    def dims(self, setting: Setting) -> list[Dim]:
        return [Dim("step_hz", 0.0, self.top_hz)]

    def __call__(self, record: Record) -> list[float]:
        from .gait import analyse

        positions = np.asarray(record.positions, dtype=np.float64)
        time_s = np.arange(len(positions)) * record.frame_s
        angles = {str(i): np.degrees(record.angles[:, i]) for i in record.driven}
        period = analyse(time_s, positions[:, :2], angles).period_s
        return [1.0 / period if period else 0.0]


class FinalOffset:
    """Where the evaluation ended, relative to the start on the ground plane (m): the naive
    descriptor, which pays a lunge in every new direction."""

    reads_contacts = False
    reach_m = 5.0

    def dims(self, setting: Setting) -> list[Dim]:
        return [Dim("offset_x", -self.reach_m, self.reach_m), Dim("offset_y", -self.reach_m, self.reach_m)]

    def __call__(self, record: Record) -> list[float]:
        xy = np.asarray(record.positions, dtype=np.float64)[:, :2]
        return [float(v) for v in xy[-1] - xy[0]]


class UprightTime:
    """Seconds before the evaluation ended (a fall or another criterion), the whole length if none."""

    reads_contacts = False

    def dims(self, setting: Setting) -> list[Dim]:
        return [Dim("upright_s", 0.0, setting.duration_s)]

    def __call__(self, record: Record) -> list[float]:
        return [(len(record.positions) - 1) * record.frame_s]


DESCRIPTORS: plugins.Registry[Descriptor] = plugins.Registry("evolution.descriptors", {
    "duty-factor": DutyFactor(),
    "torso-height": TorsoHeight(),
    "step-frequency": StepFrequency(),
    "final-offset": FinalOffset(),
    "upright-time": UprightTime(),
})


class Describer:
    """An experiment's descriptors together: their dimensions and, for a record, one clipped
    value per dimension."""

    def __init__(self, names: Sequence[str], setting: Setting):
        self.names = tuple(names)
        self.parts = [DESCRIPTORS.lookup(n) for n in self.names]
        self.dims = [d for part in self.parts for d in part.dims(setting)]
        self.reads_contacts = any(part.reads_contacts for part in self.parts)
        self._lo = np.array([d.lo for d in self.dims])
        self._hi = np.array([d.hi for d in self.dims])

    def __call__(self, record: Record) -> list[float]:
        values = np.array([v for part in self.parts for v in part(record)], dtype=np.float64)
        if len(values) != len(self.dims):
            raise ValueError(f"descriptors {', '.join(self.names)} gave {len(values)} values for {len(self.dims)} dimensions")
        return [float(v) for v in np.clip(np.nan_to_num(values, nan=0.0), self._lo, self._hi)]


def describer_for(exp: Any, model: Any) -> Describer:
    """The descriptors an experiment names (``evolution.descriptors``) on its robot model
    (`evofarm.robots.ROBOTS`: the feet are its touch sensors, or the contacts it reports)."""
    feet = tuple(n for n, _ in getattr(model, "touch", ())) or tuple(n for n, _ in getattr(model, "contacts", ()))
    return Describer(exp.evolution.descriptors, Setting(feet, exp.simulation.frames * exp.simulation.frame_s))

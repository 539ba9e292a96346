"""Provides seed 003's metronome and its fitness: the stimulus schedules, footstrikes, and the
rhythmicity, gait evenness and movement terms (section 2.5).

A schedule is a sequence of conditions, each a frequency and a number of pulses; a condition of
frequency f has a period of ``p = round(1 / (f * step_s))`` steps (0.025 s steps: 2 Hz -> 20,
1.33 Hz -> 30, 1.66 Hz -> 24) and strikes at its first step and every p steps after. Silence is a
condition of frequency 0 lasting as long as its pulses at ``silence_hz`` would. A footstrike is a
rising edge of a leg's touch sensor (off at one step, on at the next); the tracked leg is the
first.

- Rhythmicity: each strike scores ``p/2 cos(2 pi t / p) + p/2`` for the tracked leg's best
  footstrike t steps into the strike's period (0 <= t < p; none: 0), summed and divided by
  ``R = sum_c p_c I_c``: 1 when every strike has a footstrike on it, 0 half a period off.
- Evenness: ``f_e = 1 / sqrt(e + 1)``, ``e`` the mean over untracked legs of the squared difference
  of their footstrike counts from the tracked leg's. The seed prints ``sqrt(e + 1)``, but its own
  numbers (f_e climbing from 0.1 to 1 as the gap closes from 10 to 0) hold only for the inverse.
- Movement: over the strikes' periods, 1 for each in which the torso moved G or more on the
  ground plane, ``sqrt(d / G)`` otherwise, divided by the number of periods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

STEP_S = 0.025
TRAINING = ((2.0, 20), (1.33, 20), (1.66, 20))  # the seed's training conditions: Hz, pulses
TESTS = {"slow": ((1.0, 20), (1.25, 20), (2.5, 20)), "silence": ((1.33, 20), (0.0, 20), (2.0, 20))}
GOAL_M = 1.0  # G: a torso length per interval


@dataclass(frozen=True)
class Condition:
    start: int  # its first step
    period: int  # steps between strikes (of silence: the length of a pulse it stands for)
    pulses: int
    silent: bool = False

    @property
    def end(self) -> int:
        return self.start + self.period * self.pulses

    def strikes(self) -> range:
        return range(0) if self.silent else range(self.start, self.end, self.period)


@dataclass(frozen=True)
class Schedule:
    conditions: tuple[Condition, ...]

    @classmethod
    def of(cls, spec: Sequence[tuple[float, int]], step_s: float = STEP_S, silence_hz: float | None = None) -> Schedule:
        """Conditions from (frequency in Hz, pulses); frequency 0 is silence, as long as its
        pulses at ``silence_hz`` (default: the condition before it)."""
        out, at, last = [], 0, None
        for hz, pulses in spec:
            silent = hz == 0
            f = (silence_hz or last) if silent else hz
            if not f or f <= 0 or pulses < 1:
                raise ValueError(f"a condition needs a frequency > 0 (or silence after one) and pulses >= 1: {hz}, {pulses}")
            period = max(1, round(1.0 / (f * step_s)))
            out.append(Condition(at, period, pulses, silent))
            at += period * pulses
            last = hz if not silent else last
        return cls(tuple(out))

    @property
    def steps(self) -> int:
        return self.conditions[-1].end

    def strikes(self) -> list[int]:
        return [s for c in self.conditions for s in c.strikes()]

    def metronome(self) -> np.ndarray:
        """The auditory input at each step: 1 on a strike, else 0."""
        out = np.zeros(self.steps)
        out[self.strikes()] = 1.0
        return out

    @property
    def R(self) -> int:
        """The most rhythmicity a run can score (every strike hit)."""
        return sum(c.period * c.pulses for c in self.conditions if not c.silent)


def footstrikes(touch: np.ndarray) -> list[np.ndarray]:
    """Each leg's footstrike steps: rising edges of its touch column ((steps, legs), 0/1)."""
    on = np.asarray(touch) > 0.5
    rising = on[1:] & ~on[:-1]
    return [np.flatnonzero(rising[:, k]) + 1 for k in range(on.shape[1])]


def rhythmicity(schedule: Schedule, tracked: np.ndarray) -> float:
    score = 0.0
    for c in schedule.conditions:
        if c.silent:
            continue
        p = c.period
        for s in c.strikes():
            t = tracked[(tracked >= s) & (tracked < s + p)] - s
            if len(t):
                score += float(np.max(p / 2 * np.cos(2 * np.pi * t / p) + p / 2))
    return score / schedule.R


def evenness(counts: Sequence[int]) -> float:
    tracked, others = counts[0], counts[1:]
    e = sum((tracked - k) ** 2 for k in others) / len(others) if others else 0.0
    return 1.0 / math.sqrt(e + 1.0)


def movement(schedule: Schedule, xy: np.ndarray, goal_m: float = GOAL_M) -> float:
    """``xy``: (steps + 1, 2) torso positions, step 0 (the start) first; an evaluation that ended
    early has none after its end, and moves no more."""
    scores = []
    last = len(xy) - 1
    for c in schedule.conditions:
        if c.silent:
            continue
        for s in c.strikes():
            d = float(np.hypot(*(xy[min(s + c.period, last)] - xy[min(s, last)])))
            scores.append(1.0 if d >= goal_m else math.sqrt(d / goal_m))
    return sum(scores) / len(scores) if scores else 0.0


@dataclass(frozen=True)
class RhythmTerms:
    f_r: float
    f_e: float
    f_m: float
    footstrikes: tuple[int, ...]  # per leg


def terms(schedule: Schedule, touch: np.ndarray, xy: np.ndarray) -> RhythmTerms:
    """The three terms of an evaluation: touch (steps + 1, legs), xy (steps + 1, 2), step 0 first."""
    strikes = footstrikes(touch)
    counts = tuple(len(s) for s in strikes)
    return RhythmTerms(rhythmicity(schedule, strikes[0]), evenness(counts), movement(schedule, xy), counts)

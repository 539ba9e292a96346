"""Seed 003's schedule and fitness terms, checked by hand."""

import math

import numpy as np
import pytest

from evofarm.common.rhythm import TESTS, TRAINING, Schedule, evenness, footstrikes, movement, rhythmicity, terms


def test_the_training_schedule_is_1480_steps_with_strikes_every_20_30_and_24_steps():
    s = Schedule.of(TRAINING)
    assert [c.period for c in s.conditions] == [20, 30, 24]
    assert s.steps == 1480 and s.R == 1480
    strikes = s.strikes()
    assert len(strikes) == 60 and strikes[:3] == [0, 20, 40] and strikes[20] == 400 and strikes[21] == 430
    assert strikes[40] == 400 + 600 and strikes[-1] == 1480 - 24
    m = s.metronome()
    assert m.sum() == 60 and m[20] == 1 and m[21] == 0


def test_the_test_schedules():
    slow = Schedule.of(TESTS["slow"])
    assert [c.period for c in slow.conditions] == [40, 32, 16]
    silence = Schedule.of(TESTS["silence"])
    assert [c.silent for c in silence.conditions] == [False, True, False]
    assert silence.conditions[1].period == 30 and silence.steps == 600 + 600 + 400
    assert silence.R == 600 + 400 and len(silence.strikes()) == 40


def touches_at(steps: int, legs: list[list[int]]) -> np.ndarray:
    """A touch trace whose legs touch down at the given steps (and lift the step before)."""
    t = np.zeros((steps + 1, len(legs)))
    for k, downs in enumerate(legs):
        for d in downs:
            t[d, k] = 1.0
    return t


def test_footstrikes_on_every_strike_score_1_and_half_a_period_off_0():
    s = Schedule.of(TRAINING)
    on = s.strikes()
    assert rhythmicity(s, np.array(on)) == pytest.approx(1.0)
    half = [c.start + k * c.period + c.period // 2 for c in s.conditions for k in range(c.pulses)]
    assert rhythmicity(s, np.array(half)) == pytest.approx(0.0, abs=1e-12)
    assert rhythmicity(s, np.array([], dtype=int)) == 0.0
    # Stepping at twice the frequency is not punished: the best footstrike of a period counts.
    double = sorted(on + [x + c.period // 2 for c in s.conditions for x in c.strikes()])
    assert rhythmicity(s, np.array(double)) == pytest.approx(1.0)


def test_footstrikes_are_rising_edges_of_touch():
    t = np.array([[1, 0], [1, 0], [0, 1], [1, 1], [1, 0], [0, 0], [1, 1]], dtype=float)
    assert [list(x) for x in footstrikes(t)] == [[3, 6], [2, 6]], "a foot down at the start is no footstrike"


def test_a_gap_of_ten_footstrikes_gives_evenness_1_over_sqrt_101():
    assert evenness([30, 20, 20, 20]) == pytest.approx(1 / math.sqrt(101))
    assert evenness([30, 30, 30, 30]) == 1.0


def test_moving_the_goal_in_every_interval_gives_movement_1():
    s = Schedule.of(TRAINING)
    x = np.arange(s.steps + 1) * 0.06  # 1.2 m per 20 steps, more in longer periods
    xy = np.column_stack([x, np.zeros_like(x)])
    assert movement(s, xy) == 1.0
    assert movement(s, np.zeros_like(xy)) == 0.0
    one = Schedule.of([(2.0, 3)])  # three periods of 20 steps
    quarter = np.column_stack([np.arange(61) * 0.25 / 20, np.zeros(61)])
    assert movement(one, quarter) == pytest.approx(0.5), "a quarter of the goal per period: sqrt(1/4)"
    ended = quarter[:31]  # an evaluation that ended after 30 steps: the third period moves nothing
    assert movement(one, ended) == pytest.approx((0.5 + math.sqrt(10 * 0.25 / 20) + 0.0) / 3)


def test_terms_of_a_trace():
    s = Schedule.of(TRAINING)
    legs = [s.strikes(), s.strikes(), s.strikes()[::2], s.strikes()]
    t = touches_at(s.steps, legs)
    r = terms(s, t, np.zeros((s.steps + 1, 2)))
    assert r.footstrikes == (59, 59, 29, 59), "the strike at step 0 finds the feet already down"
    assert r.f_r == pytest.approx(1 - 20 / 1480) and r.f_e == pytest.approx(1 / math.sqrt(30 ** 2 / 3 + 1))

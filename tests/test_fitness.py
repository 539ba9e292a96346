"""Fitness F1-F5 and termination, against values worked out by hand on synthetic traces."""

import math

import numpy as np
import pytest

from evofarm.common import fitness as fit

FRAME = 0.032


def still(n, k=2):
    return np.zeros((n + 1, k))


def straight_walk(n, step=0.01):
    xy = np.zeros((n + 1, 2))
    xy[:, 0] = np.arange(n + 1) * step
    return xy


def test_straight_walk_f4_by_hand():
    r = fit.score("F4", straight_walk(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert r.Delta == pytest.approx(6.40) and r.delta == pytest.approx(6.40)
    assert (r.N, r.P, r.alpha, r.beta) == (640, 0, 0.0, 0.0)
    assert r.tau == pytest.approx(math.log(640))
    assert r.fitness == pytest.approx(3.5 * 6.4 + 19.25 * 6.4 + 1.4 * math.log(640))


def test_f1_weights():
    r = fit.score("F1", straight_walk(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert r.fitness == pytest.approx(3.0 * 6.4 + 15.0 * 6.4 + 1.4 * math.log(640))


def test_fall_at_frame_k_is_penalised():
    k = 100
    r = fit.score("F2", straight_walk(k, 0.002), still(k), still(k, 10), fit.FELL, FRAME)
    assert (r.N, r.P) == (k, 1)
    assert r.delta == pytest.approx(0.2 - 0.74)
    assert r.fitness == pytest.approx(3.5 * (0.2 - 0.74) + 19.25 * 0.2 + 1.4 * math.log(k))


def test_cod_kill_is_penalised():
    r = fit.score("F3", still(32), still(32), still(32, 10), fit.COD, FRAME)
    assert (r.N, r.P, r.Delta) == (32, 1, 0.0)
    assert r.fitness == pytest.approx(3.5 * -0.74 + 1.4 * math.log(32))


def test_standing_still_gets_only_the_time_reward():
    r = fit.score("F2", still(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert (r.alpha, r.beta, r.delta, r.Delta) == (0.0, 0.0, 0.0, 0.0)
    assert r.fitness == pytest.approx(1.4 * math.log(640))


def knees_moving(n, pieces_moving, amp_deg=1.0):
    """Both knees alternate +-amp in the chosen sixths of the run, still elsewhere."""
    knees = np.zeros((n + 1, 2))
    edges = np.array_split(np.arange(1, n + 1), 6)
    for p, frames in enumerate(edges):
        if p in pieces_moving:
            knees[frames, 0] = np.where(frames % 2 == 0, amp_deg, 0.0)
            knees[frames[-1], 0] = 0.0  # back at rest, so no step spills into the next piece
    return knees


def test_knee_moving_in_five_of_six_pieces_gives_no_reward():
    knees = knees_moving(600, {0, 1, 2, 3, 5})
    r = fit.score("F2", still(600), knees, np.radians(knees), fit.TIME_LIMIT, FRAME)
    assert (r.alpha, r.beta) == (0.0, 0.0)


def test_knee_moving_in_all_pieces_gives_beta_and_alpha_by_formula():
    n = 600
    knees = knees_moving(n, set(range(6)), amp_deg=1.0)
    driven = np.radians(knees)  # the driven servos are just the two knees here
    r = fit.score("F2", still(n), knees, driven, fit.TIME_LIMIT, FRAME)
    effort = float(np.abs(np.diff(driven, axis=0)).sum())
    steps = int(np.count_nonzero(np.diff(knees[:, 0])))
    assert effort == pytest.approx(steps * math.radians(1.0), rel=1e-12) and steps > 500
    assert r.beta == 1.0
    assert r.alpha == pytest.approx(n * (300 - (effort - 1.5)) / (300 * 640))
    assert r.fitness == pytest.approx(2.0 * r.alpha + 4.0 + 1.4 * math.log(n))


def test_tiny_knee_movement_below_a_quarter_degree_per_piece_gives_nothing():
    knees = knees_moving(600, set(range(6)), amp_deg=0.001)  # 50 steps of 0.001 deg = 0.05 deg per piece
    r = fit.score("F2", still(600), knees, np.radians(knees), fit.TIME_LIMIT, FRAME)
    assert r.beta == 0.0


def test_f4_and_f5_differ_on_a_back_and_forth_path():
    n = 640
    xy = np.zeros((n + 1, 2))
    xy[1::2, 0] = 0.05  # 5 cm forward on odd frames, back on even ones
    f4 = fit.score("F4", xy, still(n), still(n, 10), fit.TIME_LIMIT, FRAME)
    f5 = fit.score("F5", xy, still(n), still(n, 10), fit.TIME_LIMIT, FRAME)
    assert f4.Delta == pytest.approx(0.05 * n)
    # F5 samples at the first frame at or after every half second: ceil(k * 15.625)
    marks = [0] + [math.ceil(k * 0.5 / FRAME - 1e-9) for k in range(1, 41)]
    assert marks[:4] == [0, 16, 32, 47] and marks[-1] == 625
    marks.append(640)
    expected = sum(abs(xy[b, 0] - xy[a, 0]) for a, b in zip(marks, marks[1:]))
    assert f5.Delta == pytest.approx(expected)
    assert f5.Delta < f4.Delta / 10
    assert f4.delta == f5.delta == 0.0


def test_f5_equals_f4_on_a_straight_walk_path_length():
    xy = straight_walk(640)
    f4 = fit.score("F4", xy, still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    f5 = fit.score("F5", xy, still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert f5.Delta == pytest.approx(f4.Delta)


def test_slope_aggregation():
    a = fit.score("F2", straight_walk(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    b = fit.score("F2", still(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert fit.aggregate([a, b], "mean") == pytest.approx((a.fitness + b.fitness) / 2)
    assert fit.aggregate([a, b], "min") == b.fitness


def test_termination_criteria():
    t = fit.Termination(h_min=0.27, cod_speed=0.05, cod_start_s=1.0, frame_s=FRAME, frames=640)
    assert t.check(5, 0.0, 0.0, 0.26, 0.0, 0.0) == fit.FELL
    assert t.check(31, 0.0, 0.0, 0.30, 0.0, 0.0) is None  # 0.992 s: before the circle-of-death
    assert t.check(32, 0.0, 0.0, 0.30, 0.0, 0.0) == fit.COD  # 1.024 s, still at the start
    assert t.check(32, 0.06, 0.0, 0.30, 0.0, 0.0) is None  # outside the 5.12 cm circle
    assert t.check(640, 1.5, 0.0, 0.30, 0.0, 0.0) == fit.TIME_LIMIT
    no_cod = fit.Termination(h_min=0.0, cod_speed=0.0, cod_start_s=1.0, frame_s=FRAME, frames=640)
    assert no_cod.check(320, 0.0, 0.0, 0.01, 0.0, 0.0) is None

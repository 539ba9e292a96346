"""The gait analysis on synthetic traces."""

import numpy as np

from evofarm.common.gait import analyse, steps

T = np.arange(641) * 0.032


def test_a_periodic_servo_and_a_moving_robot_is_locomotion():
    xy = np.column_stack([T * 0.1, np.zeros_like(T)])  # 2 m in 20 s
    g = analyse(T, xy, {"LegUpperR": 15 * np.sin(2 * np.pi * T / 0.8), "AnkleR": np.zeros_like(T)})
    assert g.oscillating and g.locomotion and g.servo == "LegUpperR"
    assert abs(g.period_s - 0.8) < 0.05 and g.amplitude_deg > 10


def test_oscillating_in_place_is_not_locomotion():
    g = analyse(T, np.zeros((len(T), 2)), {"LegLowerR": 5 * np.sin(2 * np.pi * T / 0.5)})
    assert g.oscillating and not g.locomotion


def test_a_servo_that_settles_does_not_oscillate():
    g = analyse(T, np.zeros((len(T), 2)), {"LegLowerR": 20 * np.exp(-T)})
    assert not g.oscillating


def test_a_short_evaluation_does_not_oscillate():
    t = T[:100]
    g = analyse(t, np.zeros((len(t), 2)), {"LegLowerR": 15 * np.sin(2 * np.pi * t / 0.5)})
    assert not g.oscillating and g.duration_s < 5


def test_tiny_vibration_does_not_count():
    g = analyse(T, np.zeros((len(T), 2)), {"LegLowerR": 0.5 * np.sin(2 * np.pi * T / 0.5)})
    assert not g.oscillating


def test_the_period_is_the_fundamental_not_a_multiple():
    """A gait's angle repeats at every multiple of its period; the first such peak is its period
    (the ROBOTIS gait's 0.6 s, where the highest peak of the autocorrelation lay at 2.4 s)."""
    rng = np.random.default_rng(0)
    angle = 20 * np.sin(2 * np.pi * T / 0.6) + 6 * np.sin(4 * np.pi * T / 0.6 + 1) + rng.normal(0, 0.5, len(T))
    g = analyse(T, np.zeros((len(T), 2)), {"LegLowerR": angle})
    assert g.oscillating and abs(g.period_s - 0.6) < 0.04


def contacts(*feet):
    """Contact columns from strings of '1' (down) and '0' (lifted), one frame a character."""
    return np.array([[int(c) for c in col] for col in zip(*feet)], dtype=float)


def test_a_step_is_a_lift_of_one_foot_while_the_other_carries_the_robot():
    frame = 0.032  # 0.1 s is 3 frames
    left = "1111000011110000111"
    right = "1111111111111111111"
    assert steps(contacts(left, right), frame) == (2, 0)
    # too short a lift (2 frames) is no step; a lift that never comes down is none either
    assert steps(contacts("11001110001", "11111111111"), frame) == (1, 0)
    assert steps(contacts("11000", "11111"), frame) == (0, 0)
    # both feet off the ground together (a hop) counts for neither
    assert steps(contacts("110000111", "110000111"), frame) == (0, 0)
    # alternating feet
    assert steps(contacts("1000111111000111", "1111000111111000"), frame) == (2, 1)

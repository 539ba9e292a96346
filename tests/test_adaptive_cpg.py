"""Seed 000's adaptive-frequency oscillators, without a robot: one oscillator learns a sine's
frequency and keeps it; a pool of four learns the frequencies and amplitudes of a signal."""

import math

import pytest

from evofarm.common.adaptive_cpg import AdaptivePool, components


def test_one_oscillator_learns_a_sines_frequency_and_keeps_it_when_the_input_stops():
    pool = AdaptivePool([25.0], eta=0.0)  # no amplitude learning: the oscillator is driven by the sine itself
    t = pool.run(lambda t: math.sin(30.0 * t), 300.0, 1e-3)
    assert pool.omega[0] == pytest.approx(30.0, rel=0.01)
    pool.run(None, 60.0, 1e-3, t)
    assert pool.omega[0] == pytest.approx(30.0, rel=0.01)


def test_four_oscillators_learn_the_frequencies_and_amplitudes_of_a_signal():
    signal = lambda t: 0.8 * math.sin(15 * t) + math.cos(30 * t) - 1.4 * math.sin(45 * t) - 0.5 * math.cos(60 * t)
    pool = AdaptivePool([12.0, 27.0, 42.0, 57.0])
    t = pool.run(signal, 400.0, 1e-3)  # the frequencies lock
    pool.run(signal, 30.0, 1e-4, t)  # the amplitudes settle (Euler at 1 ms cuts fast ones short)
    learnt = components(pool)
    for (w, a), (w0, a0) in zip(learnt, [(15, 0.8), (30, 1.0), (45, 1.4), (60, 0.5)]):
        assert w == pytest.approx(w0, rel=0.01) and a == pytest.approx(a0, rel=0.05), learnt

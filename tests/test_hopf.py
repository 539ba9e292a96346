"""Seed 001's CPG without a robot: with Table 1's parameters each coupling matrix locks the four
oscillators to its gait's phases, at amplitude sqrt(mu) and a period of about 0.99 s."""

import math

import numpy as np
import pytest

from evofarm.common.hopf import GAITS, HopfCPG, HopfParameters

EXPECTED = {"trot": (0, 0.5, 0.5, 0), "pace": (0, 0.5, 0, 0.5), "bound": (0, 0, 0.5, 0.5)}


def settle(params, gait, seconds=6.0):
    cpg = HopfCPG(params, GAITS[gait])
    xs = np.array([list(cpg.advance(1)) for _ in range(int(seconds / cpg.dt))])
    return xs, cpg.dt


def phases_and_period(xs, dt):
    """Each oscillator's phase (of a cycle) relative to the first, from upward zero crossings."""
    ups = [np.flatnonzero((xs[:-1, i] < 0) & (xs[1:, i] >= 0)) for i in range(4)]
    period = float(np.median(np.diff(ups[0]))) * dt
    ref = ups[0][-3]
    phase = []
    for i in range(4):
        t = ups[i][ups[i] >= ref][0]
        phase.append(((t - ref) * dt / period) % 1.0)
    return phase, period


def cyclic_gap(a, b):
    d = abs(a - b) % 1.0
    return min(d, 1 - d)


@pytest.mark.parametrize("gait", sorted(EXPECTED))
def test_table_1_locks_each_gait_to_its_phases_amplitude_and_period(gait):
    params = HopfParameters()
    xs, dt = settle(params, gait)
    phase, period = phases_and_period(xs, dt)
    assert all(cyclic_gap(p, e) < 0.02 for p, e in zip(phase, EXPECTED[gait])), phase
    amplitude = xs[-2000:].max(axis=0)
    assert np.allclose(amplitude, math.sqrt(params.mu), rtol=0.02)
    assert period == pytest.approx(0.99, abs=0.02)


def test_the_walk_with_equal_frequencies_locks_to_its_four_beat_phases():
    params = HopfParameters(omega_stance=16.0, omega_swing=16.0)
    cpg = HopfCPG(params, GAITS["walk"])
    cpg.advance(60_000)  # the walk locks slowly (a minute)
    xs, dt = np.array([list(cpg.advance(1)) for _ in range(3000)]), cpg.dt
    phase, _ = phases_and_period(xs, dt)
    assert all(cyclic_gap(p, e) < 0.02 for p, e in zip(phase, (0, 0.5, 0.25, 0.75))), phase

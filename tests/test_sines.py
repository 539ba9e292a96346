"""Seed 000's sum of sines: a sum of harmonics is fitted exactly; a gait-like periodic motion
to R^2 >= 0.99 with 8 terms."""

import math

import numpy as np
import pytest

from evofarm.common import sines


def test_a_sum_of_harmonics_is_recovered_exactly():
    t = np.arange(0, 6, 0.02)
    w = 2 * math.pi / 0.6
    q = 0.3 + 0.5 * np.sin(w * t + 0.4) - 0.2 * np.cos(3 * w * t)
    params, r2 = sines.fit(t, q, w)
    assert params.shape == (8, 3) and r2 == pytest.approx(1.0)
    assert params[0][0] * math.sin(params[0][2]) == pytest.approx(0.3)
    assert params[1][:2] == pytest.approx([0.5, w]) and params[1][2] == pytest.approx(0.4)
    assert params[3][0] == pytest.approx(0.2) and params[2][0] == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(sines.evaluate(params, t), q)


def test_a_knee_like_periodic_motion_fits_to_r2_099_with_8_terms():
    t = np.arange(0, 10, 0.02)
    phase = (t / 0.6) % 1.0
    knee = 1.0 + 0.4 * np.where(phase < 0.4, np.sin(np.pi * phase / 0.4) ** 2, 0.0)  # lifted in swing only
    params, r2 = sines.fit(t, knee, 2 * math.pi / 0.6)
    assert r2 >= 0.99
    assert sines.fit(t, knee, 2 * math.pi / 0.6, terms=2)[1] < r2, "fewer terms fit worse"

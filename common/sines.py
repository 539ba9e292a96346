"""Provides seed 000's sum-of-sines trajectories (section 3.1.1): a joint's angle is
``q(t) = sum_k a_k sin(b_k t + c_k)``, K terms (the seed: 8, 24 parameters a joint), and their
fit to a recorded trajectory.

The fit takes the terms' frequencies as a constant (b = 0, the joint's mean) and the first K - 1
harmonics of the motion's base frequency, so q is linear in each term's sine and cosine parts and
the least-squares fit is exact and unique; a genome may then move the frequencies too.
"""

from __future__ import annotations

import math

import numpy as np

TERMS = 8


def fit(t: np.ndarray, q: np.ndarray, omega0: float, terms: int = TERMS) -> tuple[np.ndarray, float]:
    """The (terms, 3) rows (a, b, c) of the least-squares sum of sines of ``q(t)`` with base
    frequency ``omega0`` (rad/s), and the fit's R^2."""
    t, q = np.asarray(t, dtype=np.float64), np.asarray(q, dtype=np.float64)
    b = np.arange(terms) * omega0
    columns = [np.ones_like(t)] + [f(bk * t) for bk in b[1:] for f in (np.sin, np.cos)]
    coef, *_ = np.linalg.lstsq(np.column_stack(columns), q, rcond=None)
    rows = [(abs(coef[0]), 0.0, math.copysign(math.pi / 2, coef[0]))]  # a sin(pi/2) = the mean
    for k, bk in enumerate(b[1:]):
        s, c = coef[1 + 2 * k], coef[2 + 2 * k]  # s sin + c cos = a sin(b t + phase)
        rows.append((math.hypot(s, c), bk, math.atan2(c, s)))
    params = np.array(rows)
    residual = q - evaluate(params, t)
    total = float(np.sum((q - q.mean()) ** 2))
    return params, (1.0 - float(np.sum(residual ** 2)) / total) if total > 0 else 1.0


def evaluate(params: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """q(t) of (terms, 3) rows (a, b, c)."""
    a, b, c = np.asarray(params, dtype=np.float64).T
    return np.sum(a[:, None] * np.sin(b[:, None] * np.atleast_1d(t)[None, :] + c[:, None]), axis=0)

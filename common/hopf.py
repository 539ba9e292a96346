"""Provides seed 001's central pattern generator: four coupled modified Hopf oscillators
(section 3.1; Righetti and Ijspeert 2008), one per leg in the order left fore, right fore, left
hind, right hind.

    dx_i = alpha (mu - r_i^2) x_i - omega_i y_i
    dy_i = beta (mu - r_i^2) y_i + omega_i x_i + sum_j k_ij y_j
    omega_i = omega_stance / (exp(-b y_i) + 1) + omega_swing / (exp(b y_i) + 1)

The seed prints ``- omega x_i`` in dy and leaves out the coupling it describes in words; with
that sign there is no oscillation, so the published model's is used. Integrated by explicit
Euler at ``dt`` (1 ms); the CPG runs `WARMUP` steps before its output is used, as in the seed,
from x = (0.1, 0, 0, 0), y = 0: only the left fore leg off the fixed point, so no gait's pattern
is favoured (a start such as (1, -1, -1, 1) / 10 holds pace and bound in a trot). Trot, pace and
bound lock within the warm-up; the walk's four-beat pattern takes about a minute. ``x_i`` is the
oscillator's output (a hip's motor command is ``c_i x_i``).

Arithmetic in Python floats with libm's exp, so every CPU gives the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

WARMUP = 5000
DT = 0.001

# The published coupling matrices (rows and columns: LF, RF, LH, RH).
GAITS: dict[str, tuple[tuple[int, ...], ...]] = {
    "trot": ((0, -1, -1, 1), (-1, 0, 1, -1), (-1, 1, 0, -1), (1, -1, -1, 0)),
    "pace": ((0, -1, 1, -1), (-1, 0, -1, 1), (1, -1, 0, -1), (-1, 1, -1, 0)),
    "bound": ((0, 1, -1, -1), (1, 0, -1, -1), (-1, -1, 0, 1), (-1, -1, 1, 0)),
    "walk": ((0, -1, 1, -1), (-1, 0, -1, 1), (-1, 1, 0, -1), (1, -1, -1, 0)),
}


@dataclass(frozen=True)
class HopfParameters:
    """The six parameters the ES tunes; the defaults are the seed's Table 1 (its walking gait)."""

    mu: float = 1.75
    omega_stance: float = 16.0
    omega_swing: float = 4.0
    b: float = 50.0
    alpha: float = 10.0
    beta: float = 20.0


NAMES = ("mu", "omega_stance", "omega_swing", "b", "alpha", "beta")


def _logistic_weight(z: float) -> float:
    """1 / (exp(z) + 1), without overflow for large z."""
    if z > 700.0:
        return 0.0
    return 1.0 / (math.exp(z) + 1.0)


class HopfCPG:
    """The four oscillators; `advance` integrates them, `x` holds the outputs."""

    def __init__(self, params: HopfParameters, coupling: Sequence[Sequence[float]], dt: float = DT,
                 warmup: int = WARMUP):
        self.p, self.k, self.dt = params, [list(map(float, row)) for row in coupling], dt
        self.x = [0.1, 0.0, 0.0, 0.0]
        self.y = [0.0, 0.0, 0.0, 0.0]
        self.advance(warmup)

    def omega(self, y: float) -> float:
        p = self.p
        return p.omega_stance * _logistic_weight(-p.b * y) + p.omega_swing * _logistic_weight(p.b * y)

    def advance(self, steps: int) -> list[float]:
        """Integrates ``steps`` Euler steps; returns the outputs x (the list it keeps)."""
        p, k, dt = self.p, self.k, self.dt
        x, y = self.x, self.y
        for _ in range(steps):
            dx, dy = [0.0] * 4, [0.0] * 4
            for i in range(4):
                xi, yi = x[i], y[i]
                g = p.mu - (xi * xi + yi * yi)
                w = self.omega(yi)
                c = 0.0
                for j in range(4):
                    c += k[i][j] * y[j]
                dx[i] = p.alpha * g * xi - w * yi
                dy[i] = p.beta * g * yi + w * xi + c
            for i in range(4):
                x[i] += dt * dx[i]
                y[i] += dt * dy[i]
        return x


# The parameters a genome may evolve, with the ranges that keep them positive (docs for [hopf]).
PARAMETERS: dict[str, tuple[str, tuple[float, float]]] = {
    "mu": ("the oscillation's squared amplitude", (0.05, 5.0)),
    "omega_stance": ("frequency in the stance half (rad/s)", (0.5, 60.0)),
    "omega_swing": ("frequency in the swing half (rad/s)", (0.5, 60.0)),
    "b": ("sharpness of the stance/swing switch", (1.0, 500.0)),
    "alpha": ("convergence of x to the limit cycle", (0.5, 100.0)),
    "beta": ("convergence of y to the limit cycle", (0.5, 200.0)),
}
assert tuple(PARAMETERS) == NAMES


def hip_commands(x: Sequence[float], gains: Sequence[float], scale: float) -> list[float]:
    """Hip angles (rad) of the oscillators' outputs: ``scale * c_i * x_i`` (m_i = c_i x_i)."""
    return [scale * c * xi for c, xi in zip(gains, x)]

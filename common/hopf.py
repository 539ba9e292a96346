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


class HopfCPG:
    """The four oscillators; `advance` integrates them, `x` holds the outputs."""

    def __init__(self, params: HopfParameters, coupling: Sequence[Sequence[float]], dt: float = DT,
                 warmup: int = WARMUP):
        self.p, self.k, self.dt = params, [list(map(float, row)) for row in coupling], dt
        self.x = [0.1, 0.0, 0.0, 0.0]
        self.y = [0.0, 0.0, 0.0, 0.0]
        self.advance(warmup)

    def advance(self, steps: int) -> list[float]:
        """Integrates ``steps`` Euler steps; returns the outputs x (the list it keeps).

        The same arithmetic as the equations above in their order, unrolled over the four
        oscillators to locals: this runs 20 times a frame and was half an evaluation. A logistic
        weight 1 / (exp(z) + 1) is 0 for z > 700, where exp would overflow."""
        p, dt, exp = self.p, self.dt, math.exp
        mu, alpha, beta, b, ws, wf = p.mu, p.alpha, p.beta, p.b, p.omega_stance, p.omega_swing
        k0, k1, k2, k3 = self.k
        x, y = self.x, self.y
        x0, x1, x2, x3 = x
        y0, y1, y2, y3 = y
        for _ in range(steps):
            g0, g1 = mu - (x0 * x0 + y0 * y0), mu - (x1 * x1 + y1 * y1)
            g2, g3 = mu - (x2 * x2 + y2 * y2), mu - (x3 * x3 + y3 * y3)
            z0 = b * y0
            z1 = b * y1
            z2 = b * y2
            z3 = b * y3
            w0 = ws * (0.0 if -z0 > 700.0 else 1.0 / (exp(-z0) + 1.0)) + wf * (0.0 if z0 > 700.0 else 1.0 / (exp(z0) + 1.0))
            w1 = ws * (0.0 if -z1 > 700.0 else 1.0 / (exp(-z1) + 1.0)) + wf * (0.0 if z1 > 700.0 else 1.0 / (exp(z1) + 1.0))
            w2 = ws * (0.0 if -z2 > 700.0 else 1.0 / (exp(-z2) + 1.0)) + wf * (0.0 if z2 > 700.0 else 1.0 / (exp(z2) + 1.0))
            w3 = ws * (0.0 if -z3 > 700.0 else 1.0 / (exp(-z3) + 1.0)) + wf * (0.0 if z3 > 700.0 else 1.0 / (exp(z3) + 1.0))
            c0 = 0.0 + k0[0] * y0 + k0[1] * y1 + k0[2] * y2 + k0[3] * y3
            c1 = 0.0 + k1[0] * y0 + k1[1] * y1 + k1[2] * y2 + k1[3] * y3
            c2 = 0.0 + k2[0] * y0 + k2[1] * y1 + k2[2] * y2 + k2[3] * y3
            c3 = 0.0 + k3[0] * y0 + k3[1] * y1 + k3[2] * y2 + k3[3] * y3
            x0, y0 = x0 + dt * (alpha * g0 * x0 - w0 * y0), y0 + dt * (beta * g0 * y0 + w0 * x0 + c0)
            x1, y1 = x1 + dt * (alpha * g1 * x1 - w1 * y1), y1 + dt * (beta * g1 * y1 + w1 * x1 + c1)
            x2, y2 = x2 + dt * (alpha * g2 * x2 - w2 * y2), y2 + dt * (beta * g2 * y2 + w2 * x2 + c2)
            x3, y3 = x3 + dt * (alpha * g3 * x3 - w3 * y3), y3 + dt * (beta * g3 * y3 + w3 * x3 + c3)
        x[:] = (x0, x1, x2, x3)
        y[:] = (y0, y1, y2, y3)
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

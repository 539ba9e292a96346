"""Provides seed 000's programmable CPG: adaptive-frequency Hopf oscillators that learn the
frequencies, amplitudes and phases of a teaching signal and then reproduce it (section 2.2.2,
after Righetti, Buchli and Ijspeert 2006).

For oscillator i of a pool that learns one signal P(t):

    dx_i = gamma (mu - r_i^2) x_i - omega_i y_i + eps F + tau sin(theta_i - phi_i)
    dy_i = gamma (mu - r_i^2) y_i + omega_i x_i
    domega_i = -eps F y_i / r_i        dalpha_i = eta x_i F
    dphi_i = sin((omega_i / omega_0) theta_0 - theta_i - phi_i)
    theta_i = sgn(x_i) arccos(-y_i / r_i)     F = P - sum_i alpha_i x_i

so the pool's output ``sum_i alpha_i x_i`` comes to match P. The settings the seed leaves out are
the published model's: mu = 1, gamma = 8, eps = 0.9, eta = 0.5, tau = 2. Integrated by explicit
Euler: at 1 ms the frequencies lock, but the amplitudes of fast components come out up to 10 %
short (omega dt = 0.06 at 60 rad/s); at 0.1 ms they are within about 1 %. The phase terms (``tau``) are used only with ``phases=True`` (learning the phases of the
components relative to the first oscillator, for playback). Python floats and libm: the same
numbers on every CPU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

MU, GAMMA, EPS, ETA, TAU = 1.0, 8.0, 0.9, 0.5, 2.0


def _phase(x: float, y: float, r: float) -> float:
    c = max(-1.0, min(1.0, -y / r))
    return math.copysign(math.acos(c), x) if x != 0.0 else math.acos(c)


@dataclass
class AdaptivePool:
    """A pool of adaptive oscillators learning one signal; ``omega`` their starting frequencies."""

    omega: list[float]
    phases: bool = False
    eps: float = EPS
    eta: float = ETA
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    alpha: list[float] = field(default_factory=list)
    phi: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = len(self.omega)
        self.omega = list(map(float, self.omega))
        self.x = self.x or [1.0] * n
        self.y = self.y or [0.0] * n
        self.alpha = self.alpha or [0.0] * n
        self.phi = self.phi or [0.0] * n

    def output(self) -> float:
        return sum(a * x for a, x in zip(self.alpha, self.x))

    def step(self, teach: float | None, dt: float) -> float:
        """One Euler step learning ``teach`` (None: playback, nothing learnt); returns the output."""
        learning = teach is not None
        F = (teach - self.output()) if learning else 0.0
        x, y, w = self.x, self.y, self.omega
        r = [math.sqrt(xi * xi + yi * yi) or 1e-12 for xi, yi in zip(x, y)]
        theta = [_phase(xi, yi, ri) for xi, yi, ri in zip(x, y, r)] if self.phases else None
        for i in range(len(x)):
            g = GAMMA * (MU - r[i] * r[i])
            dx = g * x[i] - w[i] * y[i] + self.eps * F
            if theta is not None and i > 0:
                dx += TAU * math.sin(theta[i] - self.phi[i])
            dy = g * y[i] + w[i] * x[i]
            dw = -self.eps * F * y[i] / r[i]
            da = self.eta * x[i] * F
            if theta is not None and i > 0 and learning:
                self.phi[i] += dt * math.sin(w[i] / w[0] * theta[0] - theta[i] - self.phi[i])
            x[i] += dt * dx
            y[i] += dt * dy
            w[i] += dt * dw
            self.alpha[i] += dt * da
        return self.output()

    def run(self, signal: Callable[[float], float] | None, seconds: float, dt: float, t0: float = 0.0) -> float:
        """Learns ``signal(t)`` (or plays back, with None) for ``seconds``; returns the end time."""
        t = t0
        for _ in range(int(round(seconds / dt))):
            self.step(signal(t) if signal is not None else None, dt)
            t += dt
        return t


def components(pool: AdaptivePool) -> list[tuple[float, float]]:
    """(frequency, amplitude) of each oscillator, by frequency."""
    return sorted((w, abs(a) * math.sqrt(MU)) for w, a in zip(pool.omega, pool.alpha))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _theta(x: np.ndarray, y: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The seed's Eq. 10 for arrays: sgn(x) arccos(-y / r)."""
    return np.where(x >= 0.0, 1.0, -1.0) * np.arccos(np.clip(-y / r, -1.0, 1.0))


def learn(signals: np.ndarray, dt: float, omega0: np.ndarray, parents: list[int], seconds: float,
          eps: float = EPS, eta: float = ETA) -> dict[str, np.ndarray]:
    """Learns a motion: one pool of adaptive oscillators per signal (a servo's teaching signal),
    the pools coupled through their first oscillators along ``parents`` (a pool's parent's index,
    itself for the root), the seed's equations for every oscillator at once.

    Args:
        signals: (samples, servos) one period of each teaching signal, sampled every ``dt``,
            repeated for ``seconds``.
        omega0: (servos, oscillators) the starting frequencies (rad/s).
        parents: each pool's reference pool.

    Returns the learnt ``omega`` and ``alpha`` (servos, oscillators), ``phase``, each
    oscillator's phase at the motion's start (the state after whole periods: what the seed
    hands to the controller), and ``phi``, the lag each keeps behind its reference (the pool's
    first oscillator; a first oscillator, its parent pool's first).
    """
    period = len(signals)
    n, k = omega0.shape
    omega = omega0.astype(np.float64).copy()
    x, y = np.ones((n, k)), np.zeros((n, k))
    alpha, phi = np.zeros((n, k)), np.zeros((n, k))
    unwrapped = np.zeros((n, k))  # the phases, unwrapped (theta of the seed's Eq. 10, continuous)
    last = np.full((n, k), math.pi / 2)  # theta of (x, y) = (1, 0)
    ref_pool = np.array(parents)
    steps = int(round(seconds / dt / period)) * period  # whole periods: the motion's start at the end
    for step in range(steps):
        teach = signals[step % period]
        r = np.sqrt(x * x + y * y)
        r = np.where(r > 1e-12, r, 1e-12)
        theta = _theta(x, y, r)
        unwrapped += _wrap(theta - last)
        last = theta
        F = teach - np.sum(alpha * x, axis=1)
        ref_theta = np.empty((n, k))
        ref_omega = np.empty((n, k))
        ref_theta[:, 1:], ref_omega[:, 1:] = unwrapped[:, :1], omega[:, :1]
        ref_theta[:, 0], ref_omega[:, 0] = unwrapped[ref_pool, 0], omega[ref_pool, 0]
        lag = omega / ref_omega * ref_theta - unwrapped - phi
        g = GAMMA * (MU - r * r)
        dx = g * x - omega * y + eps * F[:, None]
        dy = g * y + omega * x
        dw = -eps * F[:, None] * y / r
        x, y = x + dt * dx, y + dt * dy
        omega = omega + dt * dw
        alpha = alpha + dt * eta * x * F[:, None]
        phi = phi + dt * np.sin(lag)
    # The state at the end (the motion's start again): each oscillator's phase, and its lag.
    theta = _theta(x, y, np.maximum(np.sqrt(x * x + y * y), 1e-12))
    return {"omega": omega, "alpha": alpha, "phase": theta, "phi": _wrap(phi)}


def playback(omega: np.ndarray, alpha: np.ndarray, phase: np.ndarray, t: float, speed: float = 1.0) -> np.ndarray:
    """Each pool's output at time ``t`` of playback (no teaching signal): every oscillator on its
    limit cycle (r = sqrt(mu), x = r sin theta) and phase-locked to its reference as learnt, so
    theta = phase + speed omega t, the coupled system's unperturbed solution; ``speed`` scales
    every frequency (the seed's speed change)."""
    return np.sum(alpha * math.sqrt(MU) * np.sin(phase + speed * omega * t), axis=1)

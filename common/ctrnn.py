"""Provides the continuous-time recurrent neural network (seed 002, section 3.3.1; Beer 1995).

Input neurons only scale a sensor value to [-1, 1] and pass it on. Hidden and output neurons
integrate ``tau_i dy_i/dt = -y_i + sum_j w_ji tanh(y_j + theta_j) + sum_k v_ki I_k`` with one
explicit Euler step per frame (dt = 1 frame: tau in frames; or dt = the frame's period: tau in
seconds). Every input feeds every hidden and output neuron;
hidden neurons are fully recurrent (self-connections included) and feed the outputs; outputs feed
the hidden neurons; outputs are not connected among themselves (nor to themselves).

Output biases are not in the genome: they are derived so that with ``y = 0`` and zero input each
output equals its servo's initial position (SPEC 3, the tanh form of the seed's bias rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .genome import GenomeTemplate

# Keep derived output biases finite when a servo starts at (or very near) a range end.
_OUTPUT_CLIP = 1.0 - 1e-6


@dataclass(frozen=True)
class CTRNNShape:
    """Sizes and locus ranges of a CTRNN (Table 3.1); maps genomes to networks.

    Genome order: tau of every hidden then output neuron; bias of every hidden neuron; input
    weights (one row of ``n_in`` per hidden/output neuron); hidden-row recurrent weights (one row
    of ``n_hidden + n_out`` per hidden neuron); output-row weights (one row of ``n_hidden`` per
    output neuron).
    """

    n_in: int
    n_hidden: int
    n_out: int
    tau: tuple[float, float] = (1.0, 100.0)
    bias: tuple[float, float] = (-1.0, 1.0)
    weight: tuple[float, float] = (-5.0, 5.0)

    @property
    def n_neurons(self) -> int:
        return self.n_hidden + self.n_out

    def _counts(self) -> tuple[int, int, int, int, int]:
        n, h, o = self.n_neurons, self.n_hidden, self.n_out
        return n, h, n * self.n_in, h * n, o * h

    @property
    def n_loci(self) -> int:
        return sum(self._counts())

    def template(self, layout: str) -> GenomeTemplate:
        """Returns the loci bounds (all mutable) for this shape."""
        n_tau, n_bias, n_v, n_wh, n_wo = self._counts()
        parts = [(n_tau, self.tau), (n_bias, self.bias), (n_v + n_wh + n_wo, self.weight)]
        lo = np.concatenate([np.full(k, r[0], dtype=np.float64) for k, r in parts])
        hi = np.concatenate([np.full(k, r[1], dtype=np.float64) for k, r in parts])
        return GenomeTemplate(lo, hi, np.ones(len(lo), dtype=bool), layout)

    def decode(self, values: np.ndarray, p_init: np.ndarray,
               fold: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
               dt: float = 1.0) -> CTRNN:
        """Builds the network of a genome's values.

        Args:
            values: the genome's values (``n_loci`` floats).
            p_init: each output's initial value relative to its range, in [0, 1].
            fold: turns the input weights into the weights and constant input term the network
                uses (a caller folding its scaling of the inputs; see `CTRNN.set_input_weights`).
            dt: the Euler step in the time constants' unit (1: tau in steps).
        """
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (self.n_loci,):
            raise ValueError(f"expected {self.n_loci} loci, got {values.shape}")
        p_init = np.asarray(p_init, dtype=np.float64)
        if p_init.shape != (self.n_out,):
            raise ValueError(f"expected {self.n_out} initial positions, got {p_init.shape}")
        n, h, o, i = self.n_neurons, self.n_hidden, self.n_out, self.n_in
        n_tau, n_bias, n_v, n_wh, n_wo = self._counts()
        at = 0

        def take(k: int) -> np.ndarray:
            nonlocal at
            part = values[at : at + k]
            at += k
            return part

        tau = take(n_tau)
        theta = np.empty(n)
        theta[:h] = take(n_bias)
        theta[h:] = output_bias(p_init)
        v = take(n_v).reshape(n, i)
        w = np.zeros((n, n))
        w[:h, :] = take(n_wh).reshape(h, n)
        w[h:, :h] = take(n_wo).reshape(o, h)
        v, constant = fold(v) if fold is not None else (v, None)
        return CTRNN(tau=tau if dt == 1.0 else tau / dt, theta=theta, w=w, v=v, n_out=o, constant=constant)


def output_bias(p_init: np.ndarray) -> np.ndarray:
    """Bias that makes ``tanh(0 + theta)`` map to ``p_init`` (relative position in [0, 1])."""
    target = np.clip(2.0 * np.asarray(p_init, dtype=np.float64) - 1.0, -_OUTPUT_CLIP, _OUTPUT_CLIP)
    return np.array([math.atanh(t) for t in target.tolist()])  # libm, as for tanh (see CTRNN)


class CTRNN:
    """A decoded network with its state; `step` advances it one frame.

    Args:
        tau: time constants of the hidden then output neurons, in steps.
        theta: biases of the hidden then output neurons.
        w: ``w[i, j]`` is the weight from neuron j to neuron i (hidden then output order).
        v: ``v[i, k]`` is the weight from input k to neuron i.
        n_out: the number of output neurons (the last ``n_out`` of the state).
        constant: a constant input term per neuron (see `set_input_weights`).

    The numbers do not depend on the CPU. numpy picks its tanh (and exp, arctanh) kernels and
    OpenBLAS its dot kernels by the vector units it finds (AVX2, AVX-512), and their last digits
    differ; a falling robot makes a last digit another gait, so workers on two CPUs would give
    one genome two fitnesses. So tanh is libm's, one element at a time (libm also serves the
    physics), and each weighted sum is elementwise products then numpy's fixed-order sum:
    correctly rounded operations whose order no kernel choice changes.

    Per frame numpy's call overhead is the cost (the products are ~1 us), so a step is few calls.
    The network keeps ``u = y + theta`` (what tanh reads) in one vector
    ``z = [tanh(u); inputs; 1; u]``, so that the Euler step of ``y``,
    ``dy = (dt/tau) (W tanh(y + theta) + V I + c - y)``, is ``du = [rW | rV | r(theta + c) | -rI] z``,
    each row scaled by its neuron's rate r (c is an optional constant input term). An overflowed
    state becomes NaN (inf - inf), which the evaluation sees; a network whose weights are all
    zero keeps u = theta (to the last bit or so: r theta - r theta in the sum).
    """

    def __init__(self, tau: np.ndarray, theta: np.ndarray, w: np.ndarray, v: np.ndarray, n_out: int,
                 constant: np.ndarray | None = None):
        self.rate = 1.0 / np.asarray(tau, dtype=np.float64)  # dt / tau with dt = 1 frame
        self.theta = np.asarray(theta, dtype=np.float64)
        self.w = np.asarray(w, dtype=np.float64)
        self.n_out = n_out
        self._u = self.theta.copy()  # y = 0
        self.set_input_weights(np.asarray(v, dtype=np.float64), constant)

    def set_input_weights(self, v: np.ndarray, constant: np.ndarray | None = None) -> None:
        """Replaces the input weights, one column per input (their number may change), and the
        constant input term ``c`` (a caller folding its own affine scaling of the inputs into
        the weights passes its offset here). Readouts made before no longer apply."""
        self.v = np.asarray(v, dtype=np.float64)
        n, k = len(self.theta), self.v.shape[1]
        r = self.rate[:, None]
        c = self.theta + (0.0 if constant is None else np.asarray(constant, dtype=np.float64))
        self._m = np.hstack([r * self.w, r * self.v, (self.rate * c)[:, None], -np.diag(self.rate)])
        self._terms = np.empty_like(self._m)  # the products m_ij z_j, summed along each row
        u = self._u.copy()
        self._z = np.zeros(n + k + 1 + n)
        self._firing = self._z[:n]  # tanh(u) of the current state; its tail is the outputs
        self.inputs = self._z[n : n + k]  # the next step's inputs; a caller may fill them in place
        self._one = n + k
        self._z[self._one] = 1.0
        self._u = self._z[n + k + 1 :]  # read by the product in place
        self._du = np.empty(n)
        self._out = self._firing[n - self.n_out :]
        self._u[:] = u
        self._fire()

    def _fire(self) -> None:
        """tanh(u) into the vector's head, by libm (see the class)."""
        self._firing[:] = list(map(math.tanh, self._u.tolist()))

    @property
    def y(self) -> np.ndarray:
        """The neurons' state (hidden then output order), a copy."""
        return self._u - self.theta

    def set_state(self, y) -> None:
        """Sets the neurons' state ``y`` (hidden then output order)."""
        np.add(y, self.theta, out=self._u)
        self._fire()

    def reset(self) -> None:
        self.set_state(0.0)

    def outputs(self) -> np.ndarray:
        """Output activations ``tanh(y_i + theta_i)`` in [-1, 1] for the current state."""
        return self._out.copy()

    def readout(self, outputs: np.ndarray, scale: np.ndarray, offset: np.ndarray,
                bounds: tuple[np.ndarray, np.ndarray] | None = None) -> Callable[[], np.ndarray]:
        """A function giving ``offset + scale * o[outputs]`` for the current state's outputs o,
        clipped to ``bounds`` (lo, hi) if given; it returns a buffer the next call overwrites."""
        at = len(self.theta) - self.n_out + np.asarray(outputs, dtype=np.intp)
        scale, offset = np.asarray(scale, dtype=np.float64), np.asarray(offset, dtype=np.float64)
        firing, out = self._firing, np.empty(len(at))

        def targets() -> np.ndarray:
            np.take(firing, at, out=out)
            np.multiply(out, scale, out=out)
            return np.add(out, offset, out=out)

        if bounds is None:
            return targets
        lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)

        def clipped() -> np.ndarray:
            np.minimum(targets(), hi, out=out)
            return np.maximum(out, lo, out=out)

        return clipped

    def hold(self, inputs: np.ndarray | None = None) -> None:
        """Makes the present state an equilibrium for the given inputs (or those filled in place):
        the constant input term takes what cancels every neuron's drive, so that a step with the
        same inputs leaves the state where it is (to rounding)."""
        if inputs is not None:
            self.inputs[:] = inputs
        np.multiply(self._m, self._z, out=self._terms)
        np.add.reduce(self._terms, 1, None, self._du)
        self._m[:, self._one] -= self._du

    def step(self, inputs: np.ndarray | None = None) -> np.ndarray:
        """Advances one Euler step with the given (already scaled) inputs, or with `inputs` as
        filled in place when None; returns the outputs (a view the next step overwrites)."""
        if inputs is not None:
            self.inputs[:] = inputs
        np.multiply(self._m, self._z, out=self._terms)
        np.add.reduce(self._terms, 1, None, self._du)
        self._u += self._du
        self._fire()  # the next step's recurrent input, and (its tail) the outputs
        return self._out

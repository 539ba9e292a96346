"""Micro-benchmark: the CTRNN's per-frame step cost (16/5/10 and 16/10/10).

Run: .venv/bin/python -m tests.benchmarks.bench_ctrnn
"""

from __future__ import annotations

import time

import numpy as np

from evofarm.common.ctrnn import CTRNNShape


def per_step_us(shape: CTRNNShape, steps: int = 20_000, repeats: int = 7) -> float:
    rng = np.random.default_rng(0)
    net = shape.decode(shape.template("bench").random(rng).values, np.full(shape.n_out, 0.5))
    inputs = rng.uniform(-1, 1, (steps, shape.n_in))
    best = float("inf")
    for _ in range(repeats):
        net.reset()
        t0 = time.perf_counter()
        for x in inputs:
            net.step(x)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e6


def main() -> None:
    for dims in ((16, 5, 10), (16, 10, 10)):
        us = per_step_us(CTRNNShape(*dims))
        print(f"CTRNN {dims[0]}/{dims[1]}/{dims[2]}: {us:.2f} us per frame, {us * 640 / 1000:.2f} ms per 640-frame evaluation")


if __name__ == "__main__":
    main()

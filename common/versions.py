"""Provides the evaluation version: which numbers an evaluation of a genome gives.

An evaluation is bit-identical for the same genome and the same code, and a falling robot turns
a last-digit difference into another outcome (measured: 33.0 against 24.2 for one genome across
a change of rounding). So results of two versions must not mix in one run: runs record the
version in their journal, workers send theirs with every task request, and a server refuses
workers of another version. Bump EVALUATION with any change to the numbers an evaluation gives:
physics settings, sensing, the network's arithmetic. 1 was the code before versions existed;
runs made then recorded none, and are named as such. 2: the first recorded. 3: the network's
Euler step and servo targets as products over one vector (last-digit rounding differs). 4: the
servo as Webots' (P = 10, 12.26 rad/s, 55 rad/s^2, joint damping), servo holders and 50 solver
iterations, the settings that let the DARwIn-OP's own gait walk (the fidelity gate). 5: the
network's arithmetic independent of the CPU's vector units (libm's tanh, fixed-order sums, no
BLAS): one fitness for a genome on every x86-64 worker.
"""

EVALUATION = 5


def refusal(theirs: int) -> str:
    """The error a server replies to a worker of another evaluation version."""
    return (f"evaluation version {theirs} is not this farm's {EVALUATION} "
            "(results of two versions must not mix in one run: install the farm's evofarm)")


def is_refusal(error: str) -> bool:
    return error.startswith("evaluation version ")

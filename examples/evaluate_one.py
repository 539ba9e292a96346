"""Evaluates one genome of an experiment in PyBullet, with no farm and no network: what a
worker does for each task.

    python examples/evaluate_one.py [PRESET_OR_TOML] [SEED]
"""

import sys

import numpy as np

from evofarm.robots import load
from evofarm.worker.evaluation import Evaluator

experiment = load(sys.argv[1] if len(sys.argv) > 1 else "darwin-e16")
genome = experiment.template().random(np.random.default_rng(int(sys.argv[2]) if len(sys.argv) > 2 else 1))
evaluator = Evaluator(experiment)
try:
    result = evaluator.evaluate(genome.values)
finally:
    evaluator.close()
print(f"fitness {result.fitness:.4f} ({result.reason})")
for name, value in result.to_dict().items():
    print(f"  {name} = {value}")

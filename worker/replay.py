"""Provides re-simulation of stored individuals and the gait analysis of the result."""

from __future__ import annotations

from typing import Any

from evofarm.common.experiment import Experiment
from evofarm import robots
from evofarm.common.gait import Gait, analyse

from .evaluation import Evaluation, Evaluator


def replay(exp: Experiment, record: dict[str, Any], evaluator: Evaluator | None = None) -> Evaluation:
    """Re-simulates one stored individual (a best.json / bests.jsonl / export record) with its trace."""
    genome = exp.template().from_wire(record["genome"])
    ev = evaluator or Evaluator(exp)
    return ev.evaluate(genome.values, trace=True)


def gait_of(exp: Experiment, evaluation: Evaluation) -> Gait:
    """The gait analysis of an evaluation's first trace, over the leg servos the controller drives."""
    tr = evaluation.traces[0]
    legs = [n for n in exp.controller.outputs if n in robots.ROBOTS.lookup(exp.robot.name).legs]
    return analyse(tr.column("time"), tr.rows[:, 2:4], {n: tr.column(n) for n in legs})

"""Provides the re-simulation of a run's individuals from the run directory alone."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from evofarm.common.errors import ConfigError
from evofarm.common.experiment import Experiment, experiment_from_dict
from evofarm.common.gait import Gait, analyse
from evofarm.robots import catalog

from .evaluation import Evaluation, Evaluator


def run_experiment(run_dir: Path) -> Experiment:
    path = Path(run_dir) / "experiment.toml"
    if not path.is_file():
        raise ConfigError("RUN_DIR", str(run_dir), "a run directory (it holds experiment.toml)")
    return experiment_from_dict(tomllib.loads(path.read_text()), catalog(), source=str(path))


def best_record(run_dir: Path) -> dict[str, Any]:
    path = Path(run_dir) / "best.json"
    if not path.is_file():
        raise ConfigError("RUN_DIR", str(run_dir), "a run with a best individual (no best.json yet)")
    return json.loads(path.read_text())


def replay(exp: Experiment, record: dict[str, Any], evaluator: Evaluator | None = None) -> Evaluation:
    """Re-simulates one stored individual (a best.json / bests.jsonl record) with its trace."""
    genome = exp.template().from_wire(record["genome"])
    ev = evaluator or Evaluator(exp)
    return ev.evaluate(genome.values, trace=True)


def gait_of(exp: Experiment, evaluation: Evaluation) -> Gait:
    tr = evaluation.traces[0]
    legs = [n for n in exp.controller.outputs if n.startswith(("Leg", "Ankle", "PelvY"))]
    return analyse(tr.column("time"), tr.rows[:, 2:4], {n: tr.column(n) for n in legs})

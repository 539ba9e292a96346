"""Provides the assembly of a run: experiment, seed, run directory, strategy and scheduler."""

from __future__ import annotations

import re
import secrets
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from evofarm.common.errors import ConfigError
from evofarm.common.experiment import Experiment
from evofarm.common.mutation import ConservativeGaussMutator

from .run_store import RunStore
from .scheduler import Scheduler
from .selection import STRATEGIES
from .stop import StopCondition

FARM_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")


@dataclass
class Run:
    experiment: Experiment
    farm: str
    store: RunStore
    scheduler: Scheduler


def check_farm_name(name: str) -> str:
    if not FARM_NAME.match(name):
        raise ConfigError("--farm", name, "1-64 letters, digits, '.', '_' or '-' (it becomes a Zenoh key)")
    return name


def mutator_of(exp: Experiment) -> ConservativeGaussMutator:
    e = exp.evolution
    return ConservativeGaussMutator(e.mutation_rate, e.p_small, e.p_medium, e.small, e.medium, e.sigma)


def new_run(exp: Experiment, run_dir: Path | None = None, farm: str | None = None, seed: int | None = None,
            max_evaluations: int | None = None, max_tournaments: int | None = None,
            now: float | None = None) -> Run:
    """Creates a run directory and the run's scheduler.

    The seed (given, the experiment's, or drawn) and the stop flags are written into the stored
    experiment, so the run directory alone says how to redo the run.
    """
    if run_dir is not None and (Path(run_dir) / "experiment.toml").is_file():
        raise ConfigError("--run-dir", str(run_dir), "a new directory (resuming a run is not built yet)")
    stem = Path(exp.source).stem if exp.source else "run"
    if farm is None:
        farm = Path(run_dir).name if run_dir is not None else f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_farm_name(farm)
    run_dir = Path(run_dir) if run_dir is not None else Path("runs") / farm
    seed = seed if seed is not None else exp.evolution.seed
    seed = seed if seed is not None else secrets.randbits(63)
    stop = exp.stop
    if max_evaluations is not None:
        stop = replace(stop, evaluations=max_evaluations)
    if max_tournaments is not None:
        stop = replace(stop, tournaments=max_tournaments)
    exp = replace(exp, evolution=replace(exp.evolution, seed=seed), stop=stop, source=exp.source)
    store = RunStore(run_dir)
    store.create(exp)
    e = exp.evolution
    strategy = STRATEGIES[e.strategy](exp.template(), mutator_of(exp), e.rows, e.cols, np.random.default_rng(seed))
    s = exp.stop
    scheduler = Scheduler(
        strategy,
        StopCondition(s.tournaments, s.evaluations, s.wall_time_s, s.fitness),
        max_attempts=e.max_attempts,
        pong_timeout_s=exp.farm.pong_timeout_s,
        started=time.monotonic() if now is None else now,
    )
    return Run(exp, farm, store, scheduler)

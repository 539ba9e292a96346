"""Provides the assembly of a run: experiment, seed, run directory, strategy and scheduler."""

from __future__ import annotations

import re
import secrets
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from evofarm.common import plugins, versions
from evofarm.common.errors import ConfigError
from evofarm.common.experiment import Experiment
from evofarm.common.fitness import FITNESSES
from evofarm.common.mutation import ConservativeGaussMutator

from . import records
from .population import individual_record
from .run_store import RunStore
from .scheduler import Scheduler
from .selection import STRATEGIES
from .stop import StopCondition

FARM_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
TASK_IDS_PER_EPOCH = 10**9  # task ids of each server session of a run never meet another's


@dataclass
class Run:
    experiment: Experiment
    farm: str
    store: RunStore
    scheduler: Scheduler
    journal: object = None  # a journal.Journal
    notes: list = None  # what resuming found and did, one line each


def check_farm_name(name: str) -> str:
    if not FARM_NAME.match(name):
        raise ConfigError("--farm", name, "1-64 letters, digits, '.', '_' or '-' (it becomes a Zenoh key)")
    return name


def mutator_of(exp: Experiment) -> ConservativeGaussMutator:
    e = exp.evolution
    return ConservativeGaussMutator(e.mutation_rate, e.p_small, e.p_medium, e.small, e.medium, e.sigma)


def new_run(exp: Experiment, run_dir: Path | None = None, farm: str | None = None, seed: int | None = None,
            max_evaluations: int | None = None, max_tournaments: int | None = None,
            now: float | None = None, first: tuple[list, int] | None = None) -> Run:
    """Creates a run directory and the run's scheduler.

    The seed (given, the experiment's, or drawn) and the stop flags are written into the stored
    experiment, so the run directory alone says how to redo the run. ``first``: the genomes and
    steps of `population_of_run` (with ``evolution.init = "run"``), if already read.
    """
    check_new_run_dir(run_dir)
    check_experiment(exp)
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
    if first is None and exp.evolution.init == "run":
        first = population_of_run(exp)
    first, source_steps = first or (None, 0)
    strategy = fresh_strategy(exp, first)  # before anything is written: its settings may be refused
    store = RunStore(run_dir)
    store.create(exp)
    store.lock()
    if first is not None:
        store.write_first_population(first, exp.evolution.init_run, source_steps)
    from .journal import Journal

    journal = Journal(store.journal_path)
    journal.append(records.RunStart(0, 0.0, versions.EVALUATION, farm, seed).record())
    journal.sync()
    return Run(exp, farm, store, _scheduler(exp, strategy, now), journal,
               [f"new run of {exp.source or 'an experiment'} with seed {seed}"])


def _scheduler(exp: Experiment, strategy, now: float | None, elapsed_before: float = 0.0, epoch: int = 0) -> Scheduler:
    s, e = exp.stop, exp.evolution
    fitness = FITNESSES.lookup(exp.fitness.version)
    bounds = getattr(fitness, "bounds", None)
    return Scheduler(
        strategy,
        StopCondition(s.tournaments, s.evaluations, s.wall_time_s, s.fitness),
        max_attempts=e.max_attempts,
        pong_timeout_s=exp.farm.pong_timeout_s,
        lease_life=(exp.farm.lease_factor, exp.farm.lease_min_s, exp.farm.lease_max_s),
        started=time.monotonic() if now is None else now,
        elapsed_before=elapsed_before,
        next_task_id=epoch * TASK_IDS_PER_EPOCH + 1,
        fitness_bounds=None if bounds is None else bounds(exp.simulation.frames, exp.simulation.frame_s),
    )


def check_experiment(exp: Experiment) -> None:
    """What a run refuses before it starts (`evofarm presets FILE` says the same): a strategy or
    fitness no registry has, and anything its strategy refuses when it is made (each strategy's
    and fitness' own settings are checked when the experiment loads).

    Raises:
        ConfigError: naming the field, its value and what is allowed.
    """
    STRATEGIES.lookup(exp.evolution.strategy)
    FITNESSES.lookup(exp.fitness.version)
    if exp.evolution.init != "run":  # a first population from another run is read when the run is made
        fresh_strategy(exp)


def _option(e: Any, name: str) -> Any:
    """An [evolution] setting a strategy's constructor takes: its own, or one every strategy has."""
    own = e.settings
    return getattr(own, name) if own is not None and hasattr(own, name) else getattr(e, name)


def fresh_strategy(exp: Experiment, first: list | None = None):
    """The experiment's strategy before its first result; ``first``: the genomes of its first
    population with ``evolution.init = "run"`` (`population_of_run`, or the run directory's copy)."""
    e = exp.evolution
    cls = STRATEGIES.lookup(e.strategy)
    options = {name: _option(e, name) for name in getattr(cls, "options", ())}
    if e.init != "random" and "init" not in options:
        raise ConfigError("evolution.init", e.init, f"random (strategy {e.strategy} draws its own individuals)",
                          exp.source)
    template = exp.template()
    if e.init in ("start", "around") and template.start is None:
        raise ConfigError("evolution.init", e.init, f"random (controller {exp.controller.kind} has no start genome)",
                          exp.source)
    if e.init == "run":
        if first is None:
            raise ValueError("evolution.init = 'run' needs the first population")
        options["first"] = first
    made = getattr(cls, "experiment_options", None)  # what a strategy takes of the rest of the experiment
    if made is not None:
        try:
            options.update(made(exp))
        except ValueError as err:
            raise ConfigError("evolution.descriptors", list(e.descriptors), str(err), exp.source) from None
    try:
        return cls(template, mutator_of(exp), e.rows, e.cols, np.random.default_rng(e.seed), **options)
    except ValueError as err:  # what the strategy refuses of the experiment (the grid: fewer than 2x2 cells)
        raise ConfigError("evolution.strategy", e.strategy, f"a strategy that takes these settings ({err})",
                          exp.source) from None


def population_of_run(exp: Experiment) -> tuple[list, int]:
    """The last population of the run ``evolution.init_run`` names, as this experiment's genomes,
    and the steps that run had made (incremental evolution: a run of a second experiment goes on
    from the first's population).

    Raises:
        ConfigError: no such run, a run of another network, or a population of another size.
    """
    e = exp.evolution
    if not e.init_run or not is_run_dir(e.init_run):
        raise ConfigError("evolution.init_run", e.init_run, "a run directory (with init = 'run')", exp.source)
    source = read_run(Path(e.init_run))
    if source.experiment.layout != exp.layout:
        raise ConfigError("evolution.init_run", e.init_run, "a run of the same network and genome "
                          "(its [controller] differs from this experiment's)", exp.source)
    cells = source.strategy.cells()
    wanted = e.rows * e.cols
    if len(cells) != wanted:
        raise ConfigError("evolution.init_run", e.init_run, f"a run of {wanted} individuals like this one "
                          f"(rows x cols; it has {len(cells)})", exp.source)
    template = exp.template()
    return [template.make(ind.genome.values) for ind in cells], source.strategy.steps


def check_new_run_dir(run_dir: Path | None) -> None:
    """A new run's --run-dir must not hold a run already."""
    if run_dir is not None and is_run_dir(run_dir):
        raise ConfigError("--run-dir", str(run_dir), "a new directory (give the run directory itself to resume it)")


def is_run_dir(path: str | Path) -> bool:
    return (Path(path) / "experiment.toml").is_file()


@dataclass
class Rebuilt:
    """A run's state rebuilt from its directory (see `rebuild`)."""

    experiment: Experiment
    strategy: object
    replayed: object  # recovery.Replayed
    checkpoint: dict | None
    journal_records: list
    notes: list
    first: list | None = None  # the first population's genomes of a run that started from another's
    padding: int = 0  # `Lost` records the journal needs to reach the checkpoint's count (its tail was lost)


def load_run_experiment(store: RunStore) -> Experiment:
    import tomllib

    from evofarm.common.experiment import SERVO_BEFORE_SETTINGS, experiment_from_dict
    from evofarm.robots import catalog

    if not store.exists():
        raise ConfigError("RUN_DIR", str(store.path), "a run directory (it holds experiment.toml)")
    raw = tomllib.loads(store.experiment_file.read_text())
    # A run written before the servo settings existed was simulated with the servo of then.
    simulation = raw.setdefault("simulation", {})
    if isinstance(simulation, dict) and not set(SERVO_BEFORE_SETTINGS) & set(simulation):
        simulation.update(SERVO_BEFORE_SETTINGS)
    try:
        return experiment_from_dict(raw, catalog(), str(store.experiment_file))
    except ConfigError:
        gone = plugins.missing(store.plugins())
        if gone:  # the likely cause, in one line
            raise ConfigError("RUN_DIR", str(store.path), f"its plug-in module(s) {', '.join(gone)} loaded: the run was "
                              f"made with them (EVOFARM_PLUGINS={','.join(gone)}, or install their package)") from None
        raise


def _instead(store: RunStore, name: str) -> str:
    """What a resume does when checkpoint ``name`` cannot be used: the next older one, or the journal."""
    names = [n for n, _, _ in store.checkpoints()]
    return "using an older one" if names.index(name) + 1 < len(names) else "replaying the journal from the start"


def rebuild(store: RunStore, exp: Experiment, journal_records: list, notes: list) -> Rebuilt:
    """The population as the journal says: the newest good checkpoint plus the journal after it
    (or the seeded initial population plus the whole journal). Writes nothing."""
    from .recovery import replay

    strategy, start, checkpoint_state, padding = None, 0, None, 0
    for name, state, problem in store.checkpoints():
        if state is None:
            notes.append(f"checkpoint {name} is unreadable ({problem}); {_instead(store, name)}")
            continue
        try:
            held = int(state["journal_records"])
            if held < 0:
                raise ValueError(f"journal_records {held}")
            strategy = STRATEGIES.lookup(exp.evolution.strategy).from_state(exp.template(), mutator_of(exp),
                                                                         state["strategy"])
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as err:  # valid JSON, not a whole state
            notes.append(f"checkpoint {name} is damaged ({type(err).__name__}: {err}); {_instead(store, name)}")
            continue
        if held > len(journal_records):  # the journal lost its tail: what the checkpoint holds is not lost
            notes.append(f"checkpoint {name} holds {held} journal records, the journal {len(journal_records)}: the "
                         f"checkpoint wins, the {held - len(journal_records)} missing record(s) are in it")
            padding = held - len(journal_records)
            journal_records = journal_records + [records.Lost(0).record()] * padding
        start, checkpoint_state = held, state
        break
    first = store.first_population(exp.template()) if exp.evolution.init == "run" else None
    if strategy is None:
        strategy = fresh_strategy(exp, first)
    done = replay(strategy, journal_records, start)
    return Rebuilt(exp, strategy, done, checkpoint_state, journal_records, notes, first, padding)


def salvaged(store: RunStore, exp: Experiment, found) -> tuple[list, str | None]:
    """A damaged journal's records (`journal.read`): with those after the damage when the run
    replays with them (a lost step is made again, a lost record under a newer checkpoint is not
    needed), else the good ones before it; and what was done, for the resume's note."""
    from .recovery import RecoveryError

    if found.problem is None:
        return found.records, None
    after = len(found.salvaged) - found.lost
    if not after:
        return found.records, None
    whole = records.restore_lost(found.records + found.salvaged)
    restored = sum(1 for a, b in zip(found.salvaged, whole[len(found.records):]) if a is not b)
    try:
        rebuild(store, exp, whole, [])
    except RecoveryError as err:
        return found.records, f"the {after} record(s) found after the damage do not replay ({err})"
    return whole, (f"{found.lost} damaged record(s) passed over ({restored} made again from the copy the next "
                   f"result carries); the {after} after them kept")


def read_run(run_dir: Path) -> Rebuilt:
    """A run's state for reading (replay, export, plots): nothing in the directory changes."""
    from . import journal as journal_mod

    store = RunStore(run_dir)
    exp = load_run_experiment(store)
    found = journal_mod.read(store.journal_path)
    kept, why = salvaged(store, exp, found)
    notes = [f"journal: {found.problem}; {why if kept is not found.records else f'ignoring {found.bad_tail} byte(s)'}"] \
        if found.problem else []
    return rebuild(store, exp, kept, notes)


def other_versions_note(journal_records: list) -> str | None:
    """What to tell when a run's sessions (its journal's run records) evaluated with another
    version than this evofarm's, or recorded none."""
    seen = {run.evaluation for run in records.runs(journal_records)} - {versions.EVALUATION}
    if not seen:
        return None
    known = sorted(v for v in seen if v is not None)
    what = " and ".join(([f"evaluation version {', '.join(map(str, known))}"] if known else [])
                        + (["a version it did not record"] if None in seen else []))
    return f"this run was evaluated with {what}; this evofarm's is {versions.EVALUATION}"


def settings_note(exp: Experiment) -> str | None:
    """What to tell when a run's simulation settings are not today's defaults (a run made before
    the fidelity gate replays with the settings it recorded, which cannot make a robot walk)."""
    from evofarm.common.experiment import SimulationSection

    today = SimulationSection()
    other = [f"{f} {getattr(exp.simulation, f)!r} (today {getattr(today, f)!r})"
             for f in ("substeps", "solver_iterations", "hold", "servo_gain", "servo_max_velocity",
                       "servo_acceleration", "joint_damping") if getattr(exp.simulation, f) != getattr(today, f)]
    if not other:
        return None
    return "simulated with settings other than today's defaults: " + ", ".join(other)


def _check_journal_kept(store: RunStore) -> None:
    """Refuses to resume a run whose journal is missing or empty while checkpoints say it held
    records: starting again from nothing under the run's name would bury them.

    Raises:
        ConfigError: the journal is gone or empty and a checkpoint counts records in it.
    """
    path = store.journal_path
    if path.exists() and path.stat().st_size > 0:
        return
    held = [(name, state["journal_records"]) for name, state, _ in store.checkpoints()
            if isinstance(state, dict) and isinstance(state.get("journal_records"), int) and state["journal_records"]]
    if held:
        name, n = held[0]
        what = "missing" if not path.exists() else "empty"
        raise ConfigError("RUN_DIR", str(store.path),
                          f"a run whose journal holds its records: journal.bin is {what}, {name} counts {n} "
                          "(restore journal.bin from a backup, or start a new run)")


def resume_run(run_dir: Path, farm: str | None = None, max_evaluations: int | None = None,
               max_tournaments: int | None = None, now: float | None = None) -> Run:
    """Rebuilds a run from its directory and prepares it to go on.

    Leases of the dead server are void: its individuals in evaluation are pending again, first
    in line. A stop flag given here replaces the stored one (stored back into experiment.toml).
    """
    from . import journal as journal_mod
    from .journal import Journal
    from .run_store import write_atomic

    store = RunStore(run_dir)
    exp = load_run_experiment(store)
    store.lock()  # before the journal is opened: a second server must not repair or append to it
    _check_journal_kept(store)
    stop = exp.stop
    if max_evaluations is not None:
        stop = replace(stop, evaluations=max_evaluations)
    if max_tournaments is not None:
        stop = replace(stop, tournaments=max_tournaments)
    if stop != exp.stop:
        exp = replace(exp, stop=stop)
        write_atomic(store.experiment_file, exp.to_toml())
    found = journal_mod.read(store.journal_path)
    kept, why = salvaged(store, exp, found)
    said = []
    if kept is not found.records:  # the records after the damage replay: the journal is made whole
        aside = journal_mod.keep_damaged(store.journal_path, found.good_bytes)
        journal_mod.rewrite(store.journal_path, kept)
        said.append(f"journal {store.journal_path}: {found.problem}; {why}; the bytes from {found.good_bytes} on "
                    f"copied to {aside}")
    journal = Journal(store.journal_path)
    if journal.repaired:
        said.append(journal.repaired + (f"; {why}" if why else ""))
    # The run keeps its farm name (its fleet and dashboards know it by it) unless --farm renames it;
    # runs that recorded none were named after their directory.
    named = [run.farm for run in records.runs(journal.records_on_open) if run.farm is not None]
    farm = check_farm_name(farm or (named[-1] if named else Path(run_dir).resolve().name))
    state = rebuild(store, exp, journal.records_on_open, said)
    strategy, done, checkpoint_state = state.strategy, state.replayed, state.checkpoint
    damage = list(state.notes)  # a journal cut, checkpoints passed over: said at WARNING
    journal.extend([records.Lost(0).record()] * state.padding)  # the checkpoint's records keep their numbers
    for step in done.unjournaled:
        journal.append(step.record())
    strategy.requeue_all()
    epoch = done.epoch + 1
    elapsed = max(done.elapsed_s, (checkpoint_state or {}).get("elapsed_s", 0.0))
    journal.append(records.RunStart(epoch, elapsed, versions.EVALUATION, farm).record())
    journal.sync()
    scheduler = _scheduler(exp, strategy, now, elapsed_before=elapsed, epoch=epoch)
    scheduler.last_told = next((records.told(r) for r in reversed(journal.records_on_open) if records.kind(r) in records.TOLD), None)
    scheduler.warnings.update(damage)
    scheduler.check_stop(scheduler.started)  # a run resumed past its stop condition ends at once
    if checkpoint_state:
        scheduler.counters.update(checkpoint_state.get("counters", {}))
    last_row = store.stats.last_steps()
    for row in done.progress:
        if row.steps > last_row:
            store.stats.append(row, elapsed)
    scheduler.history = store.stats.rows()
    if strategy.best is not None:
        store.best(individual_record(strategy.best, strategy.steps, strategy.evaluations))
    other = other_versions_note(journal.records_on_open)
    if other:
        state.notes.append(f"{other}: results before and after this resume are not comparable bit for bit")
    notes = state.notes + [
        f"resumed at {strategy.steps} {strategy.unit}, {strategy.evaluations} evaluations ({done.results} "
        f"results replayed from the journal after {'a checkpoint' if checkpoint_state else 'the start'})"]
    return Run(exp, farm, store, scheduler, journal, notes)

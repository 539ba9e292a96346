"""Provides experiments: TOML files with preset inheritance, typed sections and validation.

An experiment names the robot, the controller, the fitness, the evolution strategy, the
simulation settings and the stop condition (SPEC 2). A file may start from a shipped preset
(``preset = "darwin-e16"`` at the top) and override only what differs, key by key within each
section. Every field has a default (the defaults are experiment E16 of seed 002, Table 4.1);
an unknown key, a wrong type or an out-of-range value raises `ConfigError` naming the field,
the value and what is allowed.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import dataclass, field, fields
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from . import plugins
from .ctrnn import CTRNNShape
from .errors import ConfigError
from .controller import CONTROLLERS, CTRNN_SETTINGS
from .descriptors import DESCRIPTORS
from .fitness import FITNESSES
from .genome import GenomeTemplate, layout_id, plain
from .robot_info import CPG, RobotInfo
from .settings import (STRATEGY_SETTINGS, Check, boolean, build, build_keyed, choice, flat, integer, interval, names,
                       number, numbers, optional, spec, text)

__all__ = ["Check", "ConfigError", "Experiment", "experiment_from_dict", "load_experiment", "merge", "preset_names",
           "spec", "integer", "number", "choice", "boolean", "text"]

# h_min and circle-of-death speed per fitness version (seed 002, 3.2.3 and 5.2.2).
DEFAULT_H_MIN = {"F1": 0.17, "F2": 0.17, "F3": 0.17, "F4": 0.27, "F5": 0.27, "upright": 0.27, "stepping": 0.27,
                 "upright-far": 0.27, "upright-step": 0.27,
                 "imitation": 0.27, "imitation-walk": 0.27, "imitation-servo": 0.27, "imitation-servo-walk": 0.27}
DEFAULT_COD_SPEED = {"F1": 0.0, "F2": 0.0, "F3": 0.05, "F4": 0.05, "F5": 0.05}

# Network inputs and outputs of Table 4.2, with the DARwIn-OP's servo names.
LEG_SERVOS = ("PelvYR", "PelvYL", "LegUpperR", "LegUpperL", "LegLowerR", "LegLowerL", "AnkleR", "AnkleL")
ARM_SERVOS = ("ShoulderR", "ShoulderL")
IMU = ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")
INPUTS = {16: (*ARM_SERVOS, *LEG_SERVOS, *IMU), 14: (*LEG_SERVOS, *IMU), 7: (*IMU, CPG)}
OUTPUTS = {10: (*ARM_SERVOS, *LEG_SERVOS), 8: LEG_SERVOS, 9: (*LEG_SERVOS, CPG)}
E16_DRIVEN = OUTPUTS[10]


@dataclass(frozen=True)
class RobotSection:
    name: str = spec("darwin-op", text(), "robot model (see robots/)")
    arms: str = spec("straight", text(), "initial arm pose: 'straight' or 'bent' (Table 4.1)")
    legs: str = spec("walk-ready", text(), "initial leg pose")


@dataclass(frozen=True)
class ControllerSection:
    kind: str = spec("ctrnn", text(), "controller type: 'ctrnn' (seed 002's), 'walking-engine' (the ROBOTIS gait), "
                                      "'metronome-rnn' (seed 003), 'hopf-cpg' (seed 001), 'sines', 'keyframes', "
                                      "'adaptive-cpg' (seed 000), or a plug-in's; a kind's own section below")
    inputs: tuple[str, ...] = spec(INPUTS[16], names(empty=True), "input neurons: sensor names (Table 4.2; none for an open-loop kind)")
    hidden: int = spec(5, integer(0, 64), "number of hidden neurons")
    outputs: tuple[str, ...] = spec(OUTPUTS[10], names(), "output neurons: servo names or 'cpg'")
    tau: tuple[float, float] = spec((1.0, 100.0), interval(), "time-constant range (Table 3.1)")
    bias: tuple[float, float] = spec((-1.0, 1.0), interval(), "hidden-bias range (Table 3.1)")
    weight: tuple[float, float] = spec((-5.0, 5.0), interval(), "weight range (Table 3.1)")
    tau_unit: str = spec("frame", choice("frame", "s"),
                         "ctrnn: time constants in frames (dt/tau = 1/tau) or seconds (dt/tau = frame_s/tau)")
    output_bias: str = spec("logit", choice("logit", "centre-crossing"),
                            "ctrnn: output biases that put the zero state at the pose ('logit'), or also a constant "
                            "input that cancels every neuron's drive at the first readings ('centre-crossing': the "
                            "network starts at rest in the pose)")
    output_span_deg: float = spec(0.0, number(0.0, 360.0),
                                  "ctrnn: an output moves its servo at most this far around its initial angle (deg, "
                                  "within the servo's range); 0 = over the servo's whole range")
    cpg_rate: float = spec(0.1, number(0.0, 10.0, lo_open=True),
                           "ctrnn: the CPG input's phase advance (rad per frame): sin(frame * cpg_rate + o_sinus); "
                           "0.1 is the seed's (a 2.01 s period)")


@dataclass(frozen=True)
class FitnessSection:
    version: str = spec("F4", text(), "fitness function: F1-F5 (SPEC 4), upright, upright-far, upright-step, stepping "
                                      "(survival paid per second), imitation, imitation-walk (the ROBOTIS gait as a teacher), or a "
                                      "plug-in's (common/fitness.py FITNESSES)")
    h_min: float | None = spec(None, optional(number(0.0, 1.0)),
                               "end when the torso origin is below this (m); default by version; 0 = never")
    cod_speed: float | None = spec(None, optional(number(0.0, 1.0)),
                                   "circle-of-death growth (m/s); default by version; 0 = off")
    cod_start_s: float = spec(1.0, number(0.0, 60.0), "circle-of-death checked from this time on (s)")
    slopes_deg: tuple[float, ...] = spec((0.0,), numbers(-30.0, 30.0), "one evaluation per ground slope (deg)")
    slope_aggregate: str = spec("mean", choice("mean", "min"), "how slope fitnesses combine")
    settings: Any = None  # the version's own keys (its ``settings`` dataclass), None if it has none

    def __post_init__(self) -> None:
        # Resolve version-dependent defaults once, so the stored experiment is explicit.
        if self.h_min is None:
            object.__setattr__(self, "h_min", DEFAULT_H_MIN.get(self.version, 0.17))
        if self.cod_speed is None:
            object.__setattr__(self, "cod_speed", DEFAULT_COD_SPEED.get(self.version, 0.0))


@dataclass(frozen=True)
class EvolutionSection:
    strategy: str = spec("grid-tournament", text(), "selection strategy: grid-tournament, random-search, afpo, es, "
                                                    "map-elites, or a plug-in's (the server's registry); its own keys below")
    rows: int = spec(7, integer(1, 1000), "population rows (the grid tournament's 2x2 windows need 2 or more)")
    cols: int = spec(8, integer(1, 1000), "population columns (the grid tournament's: 2 or more)")
    seed: int | None = spec(None, optional(integer(0, 2**63 - 1)), "RNG seed; drawn and stored if unset")
    mutation_rate: float = spec(0.2, number(0.0, 1.0), "probability that a mutable locus mutates")
    p_small: float = spec(0.6, number(0.0, 1.0), "probability of the +-small uniform case")
    p_medium: float = spec(0.2, number(0.0, 1.0), "probability of the +-medium uniform case")
    small: float = spec(0.01, number(0.0, 1.0), "small uniform step, fraction of the range")
    medium: float = spec(0.04, number(0.0, 1.0), "medium uniform step, fraction of the range")
    sigma: float = spec(0.10, number(0.0, 10.0), "Gaussian sigma, fraction of the range")
    max_attempts: int = spec(3, integer(1, 100), "evaluation attempts before an individual is marked failed")
    init: str = spec("random", choice("random", "start", "around", "run"),
                     "grid-tournament, es: the first population uniform in the ranges, all at the controller's "
                     "start genome, around it (spread), or another run's last population (init_run)")
    init_run: str = spec("", text(), "with init = run: the run directory whose last population starts this run "
                                     "(copied into the new run: its first-population.json)")
    spread: float = spec(0.1, number(0.0, 10.0, lo_open=True),
                         "with init = around: each locus' Gaussian sigma, a fraction of its range")
    descriptors: tuple[str, ...] = spec((), names(empty=True),
                                        "behaviour descriptors each result reports (common/descriptors.py): duty-factor, "
                                        "torso-height, step-frequency, final-offset, upright-time; map-elites files by them")
    settings: Any = None  # the strategy's own keys (`settings.STRATEGY_SETTINGS`), None if it has none


@dataclass(frozen=True)
class SimulationSection:
    frame_s: float = spec(0.032, number(0.001, 1.0), "controller period (s)")
    frames: int = spec(640, integer(1, 1_000_000), "frames per evaluation")
    substeps: int = spec(2, integer(1, 100), "physics steps per frame")
    solver_iterations: int = spec(50, integer(1, 1000), "constraint-solver iterations per step")
    friction: float = spec(1.0, number(0.0, 10.0), "foot-ground friction coefficient")
    hold: str = spec("servo", choice("servo", "fixed"),
                     "servos the controller does not drive: position servos holding their pose, or rigid "
                     "('fixed': faster, but a robot with rigid hip and ankle rolls cannot walk)")
    servo_gain: float = spec(10.0, number(0.0, 1000.0, lo_open=True),
                             "servo P: target velocity per radian of error (rad/s per rad)")
    servo_max_velocity: float = spec(12.26, number(0.0, 100.0, lo_open=True), "servo speed limit (rad/s)")
    servo_acceleration: float = spec(55.0, number(0.0, 1e6),
                                     "servo acceleration limit (rad/s^2); 0 = none")
    joint_damping: float = spec(0.002, number(0.0, 10.0), "viscous damping of every servo joint (N m s/rad)")
    servo_update: str = spec("step", choice("step", "frame"),
                             "the servo's velocity law runs every physics step (Webots), or once a frame and holds "
                             "(the RoboCup 3D simulator's NAO: a velocity each 20 ms cycle)")


# What a run's experiment file written before the servo settings existed was simulated with.
SERVO_BEFORE_SETTINGS = {"servo_gain": 62.5, "servo_max_velocity": 5.76, "servo_acceleration": 0.0,
                         "joint_damping": 0.0}


@dataclass(frozen=True)
class StopSection:
    tournaments: int | None = spec(None, optional(integer(1)), "stop after this many tournaments")
    evaluations: int | None = spec(None, optional(integer(1)), "stop after this many evaluations")
    wall_time_s: float | None = spec(None, optional(number(0.0, lo_open=True)), "stop after this wall time (s)")
    fitness: float | None = spec(None, optional(number(-1e300)), "stop when the best fitness reaches this")


@dataclass(frozen=True)
class FarmSection:
    ping_interval_s: float = spec(2.0, number(0.05, 60.0), "the server pings lease holders this often (s)")
    pong_timeout_s: float = spec(20.0, number(0.1, 3600.0), "a lease holder silent this long is lost (s)")
    lease_factor: float = spec(20.0, number(1.0, 1e6), "a task evaluated longer than this many times the farm's "
                                                       "recent 95th-percentile evaluation is revoked")
    lease_min_s: float = spec(10.0, number(0.1, 1e6), "the shortest life a task's evaluation is given (s); "
                                                       "before any result: lease_factor times this")
    lease_max_s: float = spec(3600.0, number(0.1, 1e7), "the longest life a task's evaluation is given (s)")
    audit: str = spec("auto", choice("auto", "on", "off"),
                      "a result that would be the run's best counts only once another worker's evaluation agrees "
                      "(a worker outvoted gets no more tasks): on, off, or auto (on unless every endpoint is loopback)")
    audit_tolerance: float = spec(1e-6, number(0.0, 1.0), "two evaluations agree when their fitnesses differ by "
                                                          "less than this fraction")
    long_poll_s: float = spec(5.0, number(0.0, 60.0), "a task query waits this long for work (s)")
    checkpoint_s: float = spec(300.0, number(1.0, 1e6), "a checkpoint at least this often while the run makes "
                                                        "steps (s), besides every 10 x the grid's cells")


# The core's sections, which every experiment has; a controller kind adds those it owns ([gait]).
SECTIONS: dict[str, type] = {
    "robot": RobotSection,
    "controller": ControllerSection,
    "fitness": FitnessSection,
    "evolution": EvolutionSection,
    "simulation": SimulationSection,
    "stop": StopSection,
    "farm": FarmSection,
}
NOT_IDENTITY = ("farm",)  # sections the experiment's hash leaves out


def owned_sections() -> dict[str, type]:
    """Section name -> its dataclass, of every section a controller kind owns ([gait] of the
    walking engine): allowed and written with that kind only."""
    plugins.load()
    return {name: cls for kind in CONTROLLERS.values() for name, cls in sections_of(kind).items()}


def sections_of(kind: Any) -> dict[str, type]:
    """The sections a controller kind owns (a kind that owns none may say ``sections = ()``)."""
    return dict(getattr(kind, "sections", None) or {})


def top_level() -> tuple[str, ...]:
    return ("preset", "description", *SECTIONS, *owned_sections())


def fitness_settings(version: str) -> type | None:
    """The [fitness] keys a fitness version has beyond the core's (its ``settings``)."""
    plugins.load()
    return getattr(FITNESSES.get(version), "settings", None)


def strategy_settings(strategy: str) -> type | None:
    """The [evolution] keys a strategy has beyond the core's."""
    plugins.load()
    return STRATEGY_SETTINGS.get(strategy)


# Sections where a plug-in adds keys of its own: section -> (the key that names it, its settings,
# the registry of names, what the message calls it).
PLUGIN_KEYS: dict[str, tuple[str, Any, Mapping[str, Any], str]] = {
    "evolution": ("strategy", strategy_settings, STRATEGY_SETTINGS, "strategy"),
    "fitness": ("version", fitness_settings, FITNESSES, "fitness"),
}


@dataclass(frozen=True, init=False)
class Experiment:
    """A validated experiment; sections are frozen dataclasses. The sections its controller kind
    owns are in ``sections`` and read as attributes (``exp.gait``); another kind's section
    reads as its defaults."""

    description: str
    robot: RobotSection
    controller: ControllerSection
    fitness: FitnessSection
    evolution: EvolutionSection
    simulation: SimulationSection
    stop: StopSection
    farm: FarmSection = FarmSection()
    sections: Mapping[str, Any] = field(default_factory=dict, hash=False)
    source: str = field(default="", compare=False)

    def __init__(self, description: str, robot: RobotSection, controller: ControllerSection, fitness: FitnessSection,
                 evolution: EvolutionSection, simulation: SimulationSection, stop: StopSection,
                 farm: FarmSection = FarmSection(), sections: Mapping[str, Any] | None = None, source: str = "",
                 **owned: Any):
        """``owned``: sections of the kind by name (``sines=...``), as `dataclasses.replace` gives them."""
        values = dict(description=description, robot=robot, controller=controller, fitness=fitness,
                      evolution=evolution, simulation=simulation, stop=stop, farm=farm, source=source,
                      sections={**(sections or {}), **owned})
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "sections":
            raise AttributeError(name)
        if name in self.sections:
            return self.sections[name]
        cls = owned_sections().get(name)
        if cls is None:
            raise AttributeError(f"an experiment has no section {name!r}")
        return cls()

    @property
    def controller_kind(self):
        """The `controller.ControllerKind` of ``controller.kind``."""
        return CONTROLLERS.lookup(self.controller.kind)

    def to_dict(self) -> dict[str, Any]:
        """Plain data of every section (what the hash covers and the run directory stores): the
        core's, and those its controller kind owns ([gait])."""
        out: dict[str, Any] = {"description": self.description, "robot": plain(flat(self.robot)),
                               "controller": plain(flat(self.controller))}
        for name in sections_of(self.controller_kind):
            out[name] = plain(flat(getattr(self, name)))
        for name in SECTIONS:
            out.setdefault(name, plain(flat(getattr(self, name))))
        return out

    @cached_property  # the experiment is frozen; workers ask for it on every task
    def hash(self) -> str:
        """The experiment's identity: every section but [farm], whose network timings say how
        the farm runs, not what it evaluates (a changed timeout is the same experiment)."""
        identity = {k: v for k, v in self.to_dict().items() if k not in NOT_IDENTITY}
        text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @cached_property
    def layout(self) -> str:
        """Identity of the genome layout: a hash of what the controller kind says defines it."""
        return layout_id(self.controller_kind.layout(self))

    @property
    def shape(self) -> CTRNNShape:
        c = self.controller
        return CTRNNShape(len(c.inputs), c.hidden, len(c.outputs), c.tau, c.bias, c.weight)

    def template(self) -> GenomeTemplate:
        return self._template

    @cached_property
    def _template(self) -> GenomeTemplate:
        return self.controller_kind.template(self, self.layout)

    def summary(self) -> str:
        """One line in the columns of Table 4.1."""
        c, f = self.controller, self.fitness
        if self.controller.kind != "ctrnn":
            return f"{self.controller_kind.summary(self)}  arms {self.robot.arms}  {f.version}"
        used = " (used)" if any(s in c.outputs for s in ARM_SERVOS) else ""
        h_min = f"{f.h_min * 100:.0f}cm" if f.h_min else "none"
        cod = f"{f.cod_speed:g}m/s" if f.cod_speed else "off"
        slopes = "flat" if f.slopes_deg == (0.0,) else "/".join(f"{s:+g}" for s in f.slopes_deg) + "deg"
        strategy = "" if self.evolution.strategy == "grid-tournament" else f"  {self.evolution.strategy}"
        net, cpg = self.controller_kind.summary(self).split("  ")
        return f"{net}  arms {self.robot.arms}{used}  {cpg}  h_min {h_min}  COD {cod}  slope {slopes}  {f.version}{strategy}"

    def to_toml(self) -> str:
        """The experiment as a TOML file that loads back to an equal experiment."""
        lines = [f"description = {_toml_value(self.description)}"]
        for name, section in self.to_dict().items():
            if name == "description":
                continue
            lines.append(f"\n[{name}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in section.items() if v is not None]
        return "\n".join(lines) + "\n"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a valid TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


# ------------------------------------------------------------------------------------------
# Presets and loading


def _preset_files() -> dict[str, Any]:
    """Preset name -> its file: the shipped ones, then those of plug-ins (`plugins.add_presets`)
    that do not reuse a shipped name. Files starting with '_' are hidden."""
    from . import plugins

    plugins.load()
    found: dict[str, Any] = {}
    for folder in [resources.files(__package__).joinpath("presets"), *plugins.PRESET_FOLDERS]:
        if not folder.is_dir():
            continue
        for p in sorted(folder.iterdir(), key=lambda p: p.name):
            if p.name.endswith(".toml") and not p.name.startswith("_"):
                found.setdefault(p.name[:-5], p)
    return found


def preset_names() -> list[str]:
    """Names of the presets there are (shipped and plug-ins'), in Table 4.1 order."""
    def order(name: str) -> tuple[str, int, str]:
        head, _, rest = name.partition("-e")
        digits = rest[: len(rest) - len(rest.lstrip("0123456789"))]
        return (head, int(digits) if digits else -1, rest)

    return sorted(_preset_files(), key=order)


def _preset_text(name: str) -> str | None:
    path = _preset_files().get(name)
    return path.read_text() if path is not None else None


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("toml", source, f"valid TOML ({err})") from None


def _read_raw(spec_: str, seen: tuple[str, ...] = ()) -> tuple[dict[str, Any], str]:
    """Reads an experiment (preset name or TOML path) with its preset chain merged in."""
    path = Path(spec_)
    if spec_.endswith(".toml") or path.is_file():
        if not path.is_file():
            raise ConfigError("experiment", spec_, "an existing TOML file or a preset name (see `evofarm presets`)")
        try:
            text_ = path.read_text()
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError("experiment", spec_, f"a readable UTF-8 TOML file ({err})") from None
        source = str(path)
    else:
        text_ = _preset_text(spec_)
        if text_ is None:
            raise ConfigError(
                "experiment", spec_, "a preset name (" + ", ".join(preset_names()) + ") or a TOML file path"
            )
        source = spec_
    raw = _parse_toml(text_, source)
    base = raw.pop("preset", None)
    if base is None:
        return raw, source
    if not isinstance(base, str):
        raise ConfigError("preset", base, "a preset name (a string)", source)
    if base in seen or base == spec_:
        raise ConfigError("preset", base, "a preset that does not inherit from itself", source)
    if _preset_text(base) is None:
        raise ConfigError("preset", base, "one of " + ", ".join(preset_names()), source)
    parent, _ = _read_raw(base, (*seen, spec_))
    return merge(parent, raw, source), source


def merge(base: dict[str, Any], over: dict[str, Any], source: str = "") -> dict[str, Any]:
    """Overrides ``base`` with ``over``, key by key within each section. Where ``over`` changes
    the controller's kind, the sections of ``base``'s kind ([gait] of a walking-engine preset)
    are left out: a recording of a gait starts from the gait's preset."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    def kind_of(raw: dict[str, Any], default: str) -> str:
        table = raw.get("controller")
        return table.get("kind", default) if isinstance(table, dict) else default

    old = kind_of(base, ControllerSection().kind)
    new = kind_of(over, old)
    if new != old:
        keep = set(sections_of(CONTROLLERS[new])) if new in CONTROLLERS else set()
        for name in set(sections_of(CONTROLLERS[old]) if old in CONTROLLERS else ()) - keep:
            out.pop(name, None)
    tables = {*SECTIONS, *owned_sections()}
    for key, value in over.items():
        if key in tables:
            if not isinstance(value, dict):
                raise ConfigError(key, value, "a [section] table", source)
            out.setdefault(key, {})
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def load_experiment(spec_: str, catalog: Mapping[str, RobotInfo]) -> Experiment:
    """Loads a preset name or TOML path, resolves its presets and validates it.

    Raises:
        ConfigError: the file is missing or not TOML; an unknown section or key; a wrong type
            or out-of-range value; a name the robot does not have.
    """
    raw, source = _read_raw(spec_)
    return experiment_from_dict(raw, catalog, source)


def experiment_from_dict(raw: Mapping[str, Any], catalog: Mapping[str, RobotInfo], source: str = "") -> Experiment:
    """Validates plain data (a parsed TOML file without its ``preset`` key)."""
    built: dict[str, Any] = {}
    robot = raw.get("robot", {})
    if isinstance(robot, dict):  # first: a robot not here (a plug-in's) explains what follows
        built["robot"] = build(RobotSection, robot, "robot", source)
        _check_robot(built["robot"], catalog, source)
    allowed = top_level()
    for key in raw:
        if key not in allowed:
            raise ConfigError(key, raw[key], "a known key: " + ", ".join(allowed), source)
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ConfigError("description", description, "a string", source)
    tables: dict[str, Mapping[str, Any]] = {}
    for name in allowed[2:]:
        table = raw.get(name, {})
        if not isinstance(table, dict):
            raise ConfigError(name, table, "a [section] table", source)
        tables[name] = table
    for name, cls in SECTIONS.items():
        if name in built:
            continue
        if name in PLUGIN_KEYS:  # the plug-in a key names adds its own keys to the section
            key, settings_of, registry, what = PLUGIN_KEYS[name]
            built[name] = build_keyed(cls, tables[name], name, key, settings_of,
                                      {n: settings_of(n) for n in list(registry)}, what, source)
        else:
            built[name] = build(cls, tables[name], name, source)
    try:
        kind = CONTROLLERS.lookup(built["controller"].kind)
    except ConfigError as err:
        raise ConfigError(err.field, err.value, err.allowed, source) from None
    own = sections_of(kind)
    owned = {name: build(cls, tables[name], name, source) for name, cls in own.items()}
    for name, cls in owned_sections().items():
        if name not in own and build(cls, tables[name], name, source) != cls():
            owners = [k for k, v in CONTROLLERS.items() if name in sections_of(v)]
            raise ConfigError(name, f"[{name}]", f"a section only with controller.kind = {' or '.join(map(repr, owners))}",
                              source)
    exp = Experiment(description=description, source=source, sections=owned, **built)
    _check_consistency(exp, catalog, source)
    return exp


def _check_robot(r: RobotSection, catalog: Mapping[str, RobotInfo], source: str) -> None:
    robot = catalog.get(r.name)
    if robot is None:
        raise ConfigError("robot.name", r.name, "one of " + ", ".join(map(repr, catalog)), source)
    if r.arms not in robot.arm_poses:
        raise ConfigError("robot.arms", r.arms, "one of " + ", ".join(map(repr, robot.arm_poses)), source)
    if r.legs not in robot.leg_poses:
        raise ConfigError("robot.legs", r.legs, "one of " + ", ".join(map(repr, robot.leg_poses)), source)


def _check_consistency(exp: Experiment, catalog: Mapping[str, RobotInfo], source: str) -> None:
    robot = catalog[exp.robot.name]
    c = exp.controller
    try:
        kind = exp.controller_kind
        FITNESSES.lookup(exp.fitness.version)
    except ConfigError as err:
        raise ConfigError(err.field, err.value, err.allowed, source) from None
    kind.check(exp, robot, source)
    if exp.controller.kind != "ctrnn":
        for f in fields(ControllerSection):
            if f.name in CTRNN_SETTINGS and getattr(c, f.name) != f.default:
                raise ConfigError(f"controller.{f.name}", getattr(c, f.name), "a setting only with controller.kind = 'ctrnn'",
                                  source)
    for key, given, allowed in (("inputs", c.inputs, robot.input_names), ("outputs", c.outputs, robot.output_names)):
        for n in given:
            if n not in allowed:
                raise ConfigError(f"controller.{key}", n, f"a {robot.name} name: " + ", ".join(allowed), source)
    e = exp.evolution
    try:
        for name in e.descriptors:
            DESCRIPTORS.lookup(name)
    except ConfigError as err:
        raise ConfigError(err.field, err.value, err.allowed, source) from None
    if e.strategy == "map-elites" and not e.descriptors:
        raise ConfigError("evolution.descriptors", [], "a list of descriptor names (map-elites files results by them)",
                          source)
    if e.p_small + e.p_medium > 1.0:
        raise ConfigError("evolution.p_medium", e.p_medium, f"at most {1.0 - e.p_small:g} (p_small + p_medium <= 1)", source)


# ------------------------------------------------------------------------------------------
# The reference of every field


def field_reference() -> str:
    """Every experiment field as Markdown tables, from what the sections, the controller kinds,
    the strategies and the fitness versions declare (plug-ins' included): `evofarm presets
    --fields`, and docs/experiment-fields.md."""
    from .settings import rows

    plugins.load()

    def table(cls: type, prefix: str) -> list[str]:
        out = ["| field | default | meaning |", "|---|---|---|"]
        for name, default, doc in rows(cls, prefix):
            out.append(f"| `{name}` | {_shown(default)} | {doc.replace('|', '/')} |")
        return out + [""]

    lines = ["# Experiment fields", "",
             "Every field an experiment file may set, with its default and what it means. Generated by",
             "`evofarm presets --fields` from what each section, controller kind, strategy and fitness",
             "declares (a plug-in's too, when it is loaded); [experiments](experiments.md) explains them.", "",
             "## Every experiment", ""]
    for name, cls in SECTIONS.items():
        lines += [f"### `[{name}]`", ""] + table(cls, name)
    lines += ["## The sections of a controller kind", "",
              "Allowed, and written into a run's experiment, with that `controller.kind` only.", ""]
    for kind_name, kind in CONTROLLERS.items():
        for name, cls in sections_of(kind).items():
            lines += [f"### `[{name}]` (`controller.kind = \"{kind_name}\"`)", ""] + table(cls, name)
    lines += ["## The settings of a strategy", "",
              "Keys of `[evolution]` that only the strategy `evolution.strategy` names has.", ""]
    for name, cls in STRATEGY_SETTINGS.items():
        lines += [f"### `evolution.strategy = \"{name}\"`", ""] + table(cls, "evolution")
    lines += ["## The settings of a fitness", "", "Keys of `[fitness]` that only these `fitness.version`s have.", ""]
    by_class: dict[type, list[str]] = {}
    for name in list(FITNESSES):
        cls = fitness_settings(name)
        if cls is not None:
            by_class.setdefault(cls, []).append(name)
    for cls, versions in by_class.items():
        lines += [f"### `fitness.version` {', '.join(versions)}", ""] + table(cls, "fitness")
    return "\n".join(lines).rstrip() + "\n"


def _shown(value: Any) -> str:
    v = list(value) if isinstance(value, tuple) else value
    if v is None:
        return "unset"
    if isinstance(v, list) and len(v) > 6:
        return "`[" + ", ".join(_toml_value(x) for x in v[:3]) + f", …]` ({len(v)})"
    return f"`{_toml_value(v)}`"

"""Provides the controllers, by the name experiments give them (``controller.kind``): a CTRNN
wired to a robot's sensors and servos, and the walking engine. `CONTROLLERS` is the registry; a
new kind is a `ControllerKind` registered there (a plug-in: `plugins`).

The experiment names the input and output neurons (Table 4.2). Each input neuron scales its
sensor onto [-1, 1] by the sensor's range; each servo output maps ``o`` in [-1, 1] onto the
servo's range, ``lo + (o + 1) / 2 * (hi - lo)``. The CPG input neuron is fed with
``sin(frame * 0.1 + o_sinus)``, where ``o_sinus`` is the 'cpg' output neuron's activation
(0 when the experiment has no such output), seed 002, section 3.6.2 (``controller.cpg_rate``
sets another rate than 0.1 radians a frame).
"""

from __future__ import annotations

import math
from dataclasses import asdict, fields, make_dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping, Protocol, Sequence

import numpy as np

from . import cpg_controller, hopf_controller, keyframes, metronome, plugins, sines_controller, walking_engine
from .errors import ConfigError
from .genome import GenomeTemplate, plain
from .robot_info import CPG, RobotInfo
from .settings import boolean, names, number, spec

if TYPE_CHECKING:
    from .experiment import Experiment

CPG_RATE = 0.1  # radians per frame

# How a CTRNN reads its genome and runs (controller.tau_unit, output_bias, output_span_deg,
# cpg_rate). They came after genome layouts were first hashed: at their defaults they stay out of
# a layout's identity, so the genomes of older runs keep theirs.
CTRNN_SETTINGS = ("tau_unit", "output_bias", "output_span_deg", "cpg_rate")


def controller_identity(section) -> dict[str, Any]:
    """A controller section as plain data, the CTRNN settings left out where at their defaults."""
    data = plain(asdict(section))
    for f in fields(section):
        if f.name in CTRNN_SETTINGS and data[f.name] == f.default:
            del data[f.name]
    return data


class Wiring:
    """What a controller needs that no genome changes: which reading feeds which input neuron,
    the ranges, the servo mapping. Made once per experiment and order of readings (a genome's
    controller then costs a decode and a few products, not ~260 µs of setup).

    Args:
        experiment: names the inputs, outputs and initial pose.
        robot: the robot's servo and sensor ranges.
        sensors: the names of the readings given to `NetworkController.act`, in order; by
            default every servo angle (in ``robot.servos`` order) then the robot's other
            sensors. A servo input not among them reads its initial angle (a servo the
            simulation holds rigid).
    """

    def __init__(self, experiment: Experiment, robot: RobotInfo, sensors: Sequence[str] | None = None):
        c = experiment.controller
        self.shape = experiment.shape
        self.pose = robot.initial_pose(experiment.robot.legs, experiment.robot.arms)
        sensors = tuple(sensors) if sensors is not None else (*robot.servos, *robot.sensors)
        inputs = [n for n in c.inputs if n != CPG]
        self.in_lo = np.array([robot.input_range(n)[0] for n in inputs])
        self.in_hi = np.array([robot.input_range(n)[1] for n in inputs])
        self.in_scale = 2.0 / (self.in_hi - self.in_lo)
        self.cpg_in = c.inputs.index(CPG) if CPG in c.inputs else None
        self.cpg_out = c.outputs.index(CPG) if CPG in c.outputs else None
        self.sensor_slots = np.array([i for i, n in enumerate(c.inputs) if n != CPG], dtype=np.intp)

        servo_outputs = [n for n in c.outputs if n != CPG]
        self.driven = tuple(servo_outputs)
        self.driven_index = np.array([robot.servos.index(n) for n in servo_outputs], dtype=np.intp)
        self.out_slots = np.array([i for i, n in enumerate(c.outputs) if n != CPG], dtype=np.intp)
        out_lo = np.array([robot.servo_range[n][0] for n in servo_outputs])
        out_hi = np.array([robot.servo_range[n][1] for n in servo_outputs])
        start = np.array([self.pose[n] for n in servo_outputs])
        self.p_init = np.full(len(c.outputs), 0.5)  # the cpg output rests at o_sinus = 0
        self.bounds = None
        if c.output_span_deg > 0.0:
            # o in [-1, 1] moves the servo by up to the span around its initial angle (o = 0),
            # clipped to the servo's range where the span reaches past it.
            self.out_half = np.full(len(servo_outputs), math.radians(c.output_span_deg))
            self.out_mid = start
            if np.any(start - self.out_half < out_lo) or np.any(start + self.out_half > out_hi):
                self.bounds = (out_lo, out_hi)
        else:
            self.out_half = (out_hi - out_lo) / 2.0
            self.out_mid = out_lo + self.out_half  # o in [-1, 1] maps to mid + o * half
            self.p_init[self.out_slots] = (start - out_lo) / (out_hi - out_lo)
        self.dt = experiment.simulation.frame_s if c.tau_unit == "s" else 1.0  # the Euler step in tau's unit
        self.centre_crossing = c.output_bias == "centre-crossing"
        self.cpg_rate = c.cpg_rate

        # Each input neuron's scaling, (s - lo) * scale - 1, is folded into the weights:
        # V x = (V scale) s + V (-lo scale - 1), the last term the network's constant input. The
        # network then reads the readings themselves, clipped to each input's range (the same as
        # clipping the scaled value to [-1, 1]), in one call: one column per reading (zero weights
        # and a [0, 0] range for readings no input uses), then the CPG.
        self.n_readings = len(sensors)
        at = {n: j for j, n in enumerate(sensors)}
        self.read = np.array([at.get(n, -1) for n in inputs], dtype=np.intp)  # -1: not read, constant
        used = self.read >= 0
        self.used, self.columns = np.flatnonzero(used), self.read[used]
        self.clipped_pose = np.clip([self.pose.get(n, 0.0) for n in inputs], self.in_lo, self.in_hi)
        # A rigid servo's input is a constant: scale * its clipped angle, into the constant term.
        self.offset = -self.in_lo * self.in_scale - 1.0 + np.where(used, 0.0, self.in_scale * self.clipped_pose)
        self.lo, self.hi = np.zeros(len(sensors)), np.zeros(len(sensors))
        self.lo[self.columns], self.hi[self.columns] = self.in_lo[used], self.in_hi[used]

    def fold(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A genome's input weights (one column per input neuron) as the weights on the readings
        and the CPG, and the constant input term (see above)."""
        folded = np.zeros((len(v), self.n_readings))
        np.add.at(folded.T, self.columns, (v[:, self.sensor_slots[self.used]] * self.in_scale[self.used]).T)
        cpg = v[:, [self.cpg_in]] if self.cpg_in is not None else np.zeros((len(v), 0))
        return np.hstack([folded, cpg]), (v[:, self.sensor_slots] * self.offset).sum(axis=1)  # no BLAS: see CTRNN


class NetworkController:
    """Turns sensor readings into servo targets, one frame at a time.

    Args:
        wiring: the experiment's `Wiring`.
        values: the genome's values.
    """

    def __init__(self, wiring: Wiring, values: np.ndarray):
        w = self.wiring = wiring
        self.pose, self.driven, self.driven_index = w.pose, w.driven, w.driven_index
        self.cpg_out, self.cpg_slot = w.cpg_out, (w.n_readings if w.cpg_in is not None else None)
        self.cpg_rate = w.cpg_rate
        self.network = w.shape.decode(values, w.p_init, fold=w.fold, dt=w.dt)
        self._readings = self.network.inputs[: w.n_readings]
        self.last_outputs = self.network.outputs()
        self._targets = self.network.readout(w.out_slots, w.out_half, w.out_mid, w.bounds)
        self._at_rest = w.centre_crossing  # the first readings make the zero state an equilibrium

    @property
    def last_inputs(self) -> np.ndarray:
        """The input neurons' values of the last step (scaled onto [-1, 1]), in the experiment's order."""
        w = self.wiring
        raw = np.where(w.read >= 0, self._readings[w.read], w.clipped_pose)
        out = np.empty(len(w.sensor_slots) + (w.cpg_in is not None))
        out[w.sensor_slots] = (raw - w.in_lo) * w.in_scale - 1.0
        if w.cpg_in is not None:
            out[w.cpg_in] = self.network.inputs[self.cpg_slot]
        return out

    def act(self, frame: int, readings) -> np.ndarray:
        """Advances the network one frame; returns the targets of the driven servos (rad, in a
        buffer the next call overwrites).

        ``readings``: a sequence in the order of the wiring's ``sensors`` (a list is fine: it is
        read once). Per frame numpy's call overhead is the cost, not the arithmetic: few calls,
        in place."""
        clipped, w = self._readings, self.wiring
        np.minimum(readings, w.hi, out=clipped)  # np.clip's wrapper costs ~3x these two
        np.maximum(clipped, w.lo, out=clipped)  # (a positional out warns, per call, in numpy 2)
        if self.cpg_slot is not None:
            phase = float(self.last_outputs[self.cpg_out]) if self.cpg_out is not None else 0.0
            self.network.inputs[self.cpg_slot] = math.sin(frame * self.cpg_rate + phase)
        if self._at_rest:
            self.network.hold()  # centre-crossing: no drive at the first readings
            self._at_rest = False
        self.last_outputs = self.network.step()
        return self._targets()


class GaitWiring:
    """What a walking-engine controller needs that no genome changes: the servos it drives (in
    the experiment's output order), where the gyroscope's roll and pitch rates are among the
    readings, the scaling of the inputs a trace shows.

    Args:
        experiment: a ``controller.kind = "walking-engine"`` experiment.
        robot: the robot's servo and sensor ranges.
        sensors: the names of the readings given to `GaitController.act`, in order.
    """

    def __init__(self, experiment: Experiment, robot: RobotInfo, sensors: Sequence[str]):
        c, sensors = experiment.controller, tuple(sensors)
        self.experiment = experiment
        self.pose = robot.initial_pose(experiment.robot.legs, experiment.robot.arms)
        self.driven = tuple(c.outputs)
        self.driven_index = np.array([robot.servos.index(n) for n in c.outputs], dtype=np.intp)
        self.body = walking_engine.BODIES[robot.name]
        self.engine_index = [self.body.joints.index(n) for n in c.outputs]
        self.gyro = (sensors.index("gyro_x"), sensors.index("gyro_y"))
        lo = np.array([robot.servo_range[n][0] for n in c.outputs])
        hi = np.array([robot.servo_range[n][1] for n in c.outputs])
        self.out_half, self.out_mid = (hi - lo) / 2.0, (hi + lo) / 2.0
        self.inputs = [(sensors.index(n), *robot.input_range(n)) for n in c.inputs if n in sensors]

    def parameters(self, values: np.ndarray) -> walking_engine.GaitParameters:
        """The gait of a genome: one locus per evolvable parameter (fixed loci hold their value)."""
        given = dict(zip(walking_engine.EVOLVABLE, map(float, values)))
        return walking_engine.GaitParameters(balance=self.experiment.gait.balance, **given)


class GaitController:
    """The ROBOTIS walking engine as a controller: the engine's ticks that fill a frame (the
    DARwIn-OP's four 8 ms ticks per 32 ms frame, the Webots gait manager's rule; the NAO's one
    per 20 ms cycle), the last tick's angles the servo targets.

    Args:
        wiring: the experiment's `GaitWiring`.
        values: the genome's values (the gait's parameters).
    """

    def __init__(self, wiring: GaitWiring, values: np.ndarray):
        w = self.wiring = wiring
        self.pose, self.driven, self.driven_index = w.pose, w.driven, w.driven_index
        self.engine = walking_engine.WalkingEngine(w.parameters(values), w.body)
        frame_ms = w.experiment.simulation.frame_s * 1000.0
        self.ticks = max(1, int(round(frame_ms / w.body.tick_ms)))
        self._targets = np.array([self.pose[n] for n in self.driven])
        self._readings: Sequence[float] = ()

    @property
    def last_outputs(self) -> np.ndarray:
        """The last targets as outputs in [-1, 1] over each servo's range (a network's outputs)."""
        return (self._targets - self.wiring.out_mid) / self.wiring.out_half

    @property
    def last_inputs(self) -> np.ndarray:
        """The inputs of the last frame (those among the readings), scaled onto [-1, 1]."""
        if not self._readings:
            return np.zeros(len(self.wiring.inputs))
        return np.array([(min(max(self._readings[j], lo), hi) - lo) * 2.0 / (hi - lo) - 1.0
                         for j, lo, hi in self.wiring.inputs])

    def act(self, frame: int, readings) -> np.ndarray:
        """Runs the engine one frame; returns the targets of the driven servos (rad, in a buffer
        the next call overwrites)."""
        self._readings = readings
        roll, pitch = readings[self.wiring.gyro[0]], readings[self.wiring.gyro[1]]
        tick = self.engine.tick
        for _ in range(self.ticks - 1):
            tick(roll, pitch)
        angles = tick(roll, pitch)
        out = self._targets
        for k, i in enumerate(self.wiring.engine_index):
            out[k] = angles[i]
        return out


class Controller(Protocol):
    """One genome's controller, for one evaluation (made fresh for each)."""

    pose: dict[str, float]  # the servo angles it starts from
    driven: tuple[str, ...]  # the servos it drives, in the order of `act`'s targets
    driven_index: np.ndarray  # their indices in the robot's servos
    last_inputs: np.ndarray  # its inputs and outputs of the last frame, scaled onto [-1, 1],
    last_outputs: np.ndarray  # in the experiment's controller.inputs and .outputs order (traces)

    def act(self, frame: int, readings: Sequence[float]) -> np.ndarray: ...


class ControllerKind(Protocol):
    """What a ``controller.kind`` brings: its genome layout, its checks, its controllers."""

    sections: Mapping[str, type]  # the experiment's sections it owns (allowed with it only): name -> dataclass

    def layout(self, exp: Experiment) -> dict[str, Any]:
        """The plain data whose hash identifies its genome layout."""

    def template(self, exp: Experiment, layout: str) -> GenomeTemplate:
        """The genome's loci: ranges and mutable flags."""

    def check(self, exp: Experiment, robot: RobotInfo, source: str) -> None:
        """Raises `ConfigError` where the experiment does not fit this kind and robot."""

    def maker(self, exp: Experiment, robot: RobotInfo, sensors: Sequence[str]) -> tuple[Any, Callable[[np.ndarray], Controller]]:
        """The wiring to a robot's readings (named ``sensors``, in order) and ``make(values)``."""

    def summary(self, exp: Experiment) -> str:
        """One line for `evofarm presets`."""


class CTRNNKind:
    """The seed's controller: a CTRNN over the named sensors and servos (with or without the CPG input)."""

    sections: dict[str, type] = {}

    def layout(self, exp: Experiment) -> dict[str, Any]:
        return controller_identity(exp.controller)

    def template(self, exp: Experiment, layout: str) -> GenomeTemplate:
        return exp.shape.template(layout)

    def check(self, exp: Experiment, robot: RobotInfo, source: str) -> None:
        c = exp.controller
        if not c.inputs:
            raise ConfigError("controller.inputs", [], "a non-empty list of names", source)
        if c.tau[0] <= 0.0:
            raise ConfigError("controller.tau", list(c.tau), "time constants above 0", source)
        if c.tau_unit == "s" and c.tau[0] < exp.simulation.frame_s:
            raise ConfigError("controller.tau", list(c.tau), f"time constants of at least one frame "
                              f"({exp.simulation.frame_s:g} s) with tau_unit = 's'", source)
        if CPG in c.outputs and CPG not in c.inputs:
            raise ConfigError("controller.outputs", "cpg", "'cpg' only with a 'cpg' input (it sets its phase)", source)

    def maker(self, exp: Experiment, robot: RobotInfo, sensors: Sequence[str]):
        wiring = Wiring(exp, robot, sensors)
        return wiring, lambda values: NetworkController(wiring, values)

    def summary(self, exp: Experiment) -> str:
        c = exp.controller
        return f"{len(c.inputs)}/{c.hidden}/{len(c.outputs)}  CPG {'yes' if CPG in c.inputs else 'no'}"


def _gait_section() -> type:
    """The walking engine's parameters (`walking_engine.PARAMETERS`) as a section, and which of
    them a genome evolves (each within its range; the others are fixed at their value)."""
    defaults = walking_engine.GaitParameters()
    items: list[tuple[str, type, Any]] = [
        ("evolve", tuple, spec((), names(walking_engine.EVOLVABLE, empty=True),
                               "parameters a genome evolves, each within its range; the others stay as set"))]
    for name, (doc, (lo, hi)) in walking_engine.PARAMETERS.items():
        value = getattr(defaults, name)
        if isinstance(value, bool):
            items.append((name, bool, spec(value, boolean(), doc)))
        else:
            items.append((name, float, spec(value, number(lo, hi), f"{doc}, {lo:g} to {hi:g}")))
    return make_dataclass("GaitSection", items, frozen=True)


GaitSection = _gait_section()


class WalkingEngineKind:
    """The ROBOTIS walking engine, its parameters in the experiment's [gait] section."""

    sections = {"gait": GaitSection}

    def layout(self, exp: Experiment) -> dict[str, Any]:
        return {"controller": controller_identity(exp.controller), "gait": plain(asdict(exp.gait))}

    def template(self, exp: Experiment, layout: str) -> GenomeTemplate:
        # One locus per gait parameter: an evolved one spans its range, a fixed one is its value.
        evolved = [n in exp.gait.evolve for n in walking_engine.EVOLVABLE]
        bounds = np.array([walking_engine.PARAMETERS[n][1] if e else (getattr(exp.gait, n),) * 2
                           for n, e in zip(walking_engine.EVOLVABLE, evolved)], dtype=np.float64)
        return GenomeTemplate(bounds[:, 0].copy(), bounds[:, 1].copy(), np.array(evolved, dtype=bool), layout)

    def check(self, exp: Experiment, robot: RobotInfo, source: str) -> None:
        c = exp.controller
        for n in c.inputs:
            if n not in robot.sensors:
                raise ConfigError("controller.inputs", n, "a sensor (the walking engine's trace shows sensors): "
                                  + ", ".join(robot.sensors), source)
        body = walking_engine.BODIES.get(robot.name)
        if body is None:
            raise ConfigError("controller.kind", WALKING_ENGINE, "a controller of a robot the walking engine knows: "
                              + ", ".join(walking_engine.BODIES), source)
        for n in c.outputs:
            if n not in body.joints:
                raise ConfigError("controller.outputs", n, "a servo the walking engine drives: "
                                  + ", ".join(body.joints), source)

    def maker(self, exp: Experiment, robot: RobotInfo, sensors: Sequence[str]):
        wiring = GaitWiring(exp, robot, sensors)
        return wiring, lambda values: GaitController(wiring, values)

    def summary(self, exp: Experiment) -> str:
        g = exp.gait
        evolved = f"evolving {', '.join(g.evolve)}" if g.evolve else "fixed"
        return (f"walking engine ({len(exp.controller.outputs)} servos, {evolved})  step {g.x_move:g}mm  "
                f"period {g.period_ms:g}ms")


WALKING_ENGINE = "walking-engine"
CONTROLLERS: plugins.Registry[ControllerKind] = plugins.Registry("controller.kind", {"ctrnn": CTRNNKind(), WALKING_ENGINE: WalkingEngineKind(),
                                          metronome.KIND: metronome.MetronomeKind(), hopf_controller.KIND: hopf_controller.HopfKind(),
                                          sines_controller.KIND: sines_controller.SinesKind(),
                                          keyframes.KIND: keyframes.KeyframesKind(), cpg_controller.KIND: cpg_controller.CpgKind()})


def controller_maker(experiment: Experiment, robot: RobotInfo, sensors: Sequence[str]):
    """The wiring of an experiment's controller kind to a robot's readings, and the function that
    makes a genome's controller from it: ``make(values)``."""
    return CONTROLLERS.lookup(experiment.controller.kind).maker(experiment, robot, sensors)


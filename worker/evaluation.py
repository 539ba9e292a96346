"""Provides the evaluation of a genome: simulate, terminate, score (SPEC 4).

One `Evaluator` per process loads the robot once and reuses its world for every genome of an
experiment. A frame: read the sensors, step the network, command the servos, run the physics
sub-steps, record the robot's position and servo angles, test the termination criteria.
Frame 0 is the initial state. On sloped ground the genome is evaluated once per slope and the
fitnesses are combined (mean or min). Usable without any network.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from evofarm.common import fitness as fit
from evofarm.common.controller import controller_maker
from evofarm.common.descriptors import describer_for
from evofarm.common.experiment import Experiment
from evofarm.common.robot_info import RobotInfo
from evofarm import robots

from .simulation import IMU, RobotWorld, SimulationError, as_array

Progress = Callable[[int], None]


@dataclass
class Trace:
    """Per-frame columns of one evaluation (one slope), frame 0 first."""

    columns: list[str]
    rows: np.ndarray  # (N + 1, len(columns))

    def column(self, name: str) -> np.ndarray:
        return self.rows[:, self.columns.index(name)]

    def write_csv(self, path: str) -> None:
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns)
            for row in self.rows:
                w.writerow([int(row[0])] + [f"{v:.6g}" for v in row[1:]])


@dataclass
class Evaluation:
    """The result of evaluating one genome: fitness, components per slope, optional traces."""

    fitness: float
    components: list[fit.Result]
    slopes_deg: tuple[float, ...]
    traces: list[Trace] = field(default_factory=list)
    descriptors: list[float] | None = None  # the experiment's behaviour descriptors, on the first slope

    @property
    def reason(self) -> str:
        return self.components[0].reason if len(self.components) == 1 else "; ".join(
            f"{s:+g}deg: {c.reason}" for s, c in zip(self.slopes_deg, self.components)
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain data: the fitness, the first slope's components (flat) and every slope's."""
        first = self.components[0].to_dict()
        out: dict[str, Any] = {**first, "fitness": self.fitness, "reason": self.reason}
        if self.descriptors is not None:
            out["descriptors"] = list(self.descriptors)
        if len(self.components) > 1:
            out["slopes"] = [{"slope_deg": s, **c.to_dict()} for s, c in zip(self.slopes_deg, self.components)]
        return out


class Evaluator:
    """Evaluates genomes of one experiment in a world loaded once.

    Args:
        experiment: the experiment (robot, controller, fitness, simulation).
        robot: its `RobotInfo` (from `evofarm.robots.catalog()`).
        world: a world to reuse; by default one is made (headless).
    """

    def __init__(self, experiment: Experiment, robot: RobotInfo | None = None, world: RobotWorld | None = None,
                 gui: bool = False):
        self.experiment = experiment
        self.model = robots.ROBOTS.lookup(experiment.robot.name)
        self.robot = robot or self.model.info
        self._world_args = (experiment.simulation, self.model, gui, self.rigid_servos(experiment, self.robot))
        self.world = world or RobotWorld(*self._world_args)
        # The controller's wiring to the world's readings (a rebuilt world reads the same).
        self.wiring, self.make_controller = controller_maker(experiment, self.robot, self.world.sensed)
        f, s = experiment.fitness, experiment.simulation
        self.termination = fit.Termination(f.h_min, f.cod_speed, f.cod_start_s, s.frame_s, s.frames)
        self.fitness = fit.fitness_for(experiment, self.robot)
        self.describer = describer_for(experiment, self.model) if experiment.evolution.descriptors else None
        self.reads_contacts = getattr(self.fitness, "reads_contacts", False) or bool(
            self.describer and self.describer.reads_contacts)
        self.schedule = getattr(self.wiring, "schedule", None)  # a timed stimulus the fitness reads

    @staticmethod
    def rigid_servos(experiment: Experiment, robot: RobotInfo) -> dict[str, float] | None:
        """With ``simulation.hold = "fixed"``, the servos the controller does not drive are rigid at
        their initial angle (half the joints simulate in half the time, but a humanoid with rigid
        hip and ankle rolls cannot walk: the fidelity gate's tests)."""
        if experiment.simulation.hold != "fixed":
            return None
        pose = robot.initial_pose(experiment.robot.legs, experiment.robot.arms)
        return {n: pose[n] for n in robot.servos if n not in experiment.controller.outputs}

    def close(self) -> None:
        self.world.close()

    def evaluate(
        self,
        values: np.ndarray,
        trace: bool = False,
        progress: Progress | None = None,
        push: tuple[float, float, float] | None = None,
        push_frames: int = 0,
    ) -> Evaluation:
        """Simulates a genome on every slope of the experiment and scores it.

        Args:
            values: the genome's values.
            trace: also return the per-frame trace of each slope.
            progress: called with the frame reached, every frame (the worker's pong uses it).
            push: a force (N, world frame) on the torso during the first ``push_frames`` frames.

        Raises:
            SimulationError: the simulation produced non-finite numbers.
        """
        slopes = self.experiment.fitness.slopes_deg
        results, traces, described = [], [], []
        try:
            for slope in slopes:
                result, descriptors, tr = self._run(values, slope, trace, progress, push, push_frames)
                results.append(result)
                described.append(descriptors)
                if tr is not None:
                    traces.append(tr)
        except Exception:
            # A blown-up simulation leaves state behind that restoreState does not clear
            # (measured: the next genome collapsed at frame 3); start a clean world.
            self.world.close()
            self.world = RobotWorld(*self._world_args)
            raise
        total = fit.aggregate(results, self.experiment.fitness.slope_aggregate)
        return Evaluation(total, results, slopes, traces, described[0])

    def _run(self, values, slope, trace, progress, push, push_frames):
        exp, world, term = self.experiment, self.world, self.termination
        ctrl = self.make_controller(np.asarray(values, dtype=np.float64))
        frames = exp.simulation.frames
        # Per frame, as appended (cheaper than writing numpy rows): the robot's position and the
        # world's readings (joint angles, accelerometer, gyroscope), which are the network's input.
        path, readings = [], []
        extra = np.empty((frames + 1, len(exp.controller.inputs) + len(exp.controller.outputs))) if trace else None
        # Joint targets in the world's joint order; the network drives some (or all) of them.
        joint_targets = np.array([ctrl.pose[world.servos[k]] for k in world.movable])
        slots = np.searchsorted(world.movable, ctrl.driven_index)
        direct = np.array_equal(slots, np.arange(len(joint_targets)))  # the network drives every joint
        act, drive, step, sense, check = ctrl.act, world.drive, world.step_frame, world.sense, term.check
        # The feet's contacts cost a query a frame: recorded for a trace or a fitness that reads them.
        feet = world.contacts if world.contact_names and (trace or self.reads_contacts) else None
        contacts = []

        world.start(ctrl.pose, slope)
        o, r = sense(first=True)
        path.append(o)
        readings.append(r)
        if feet is not None:
            contacts.append(feet())
        x0, y0 = o[0], o[1]
        if extra is not None:
            extra[0] = np.concatenate([np.zeros(len(exp.controller.inputs)), ctrl.last_outputs])
        reason, n = fit.TIME_LIMIT, frames
        with np.errstate(over="ignore", invalid="ignore"):  # non-finite values are caught here, as errors
            for i in range(1, frames + 1):
                targets = act(i - 1, r)
                if direct:
                    drive(targets.tolist())
                else:
                    joint_targets[slots] = targets
                    drive(joint_targets.tolist())
                step(push if i <= push_frames else None)
                o, r = sense()
                path.append(o)
                readings.append(r)
                if feet is not None:
                    contacts.append(feet())
                # A NaN anywhere (a network output, hence a target, or the physics) reaches the
                # base within the frame (measured); outputs are tanh, so never infinite.
                if not math.isfinite(o[0] + o[1] + o[2]):
                    what = "network output" if not np.isfinite(ctrl.last_outputs).all() else "simulation state"
                    raise SimulationError(f"non-finite {what} at frame {i}")
                if extra is not None:
                    extra[i] = np.concatenate([ctrl.last_inputs, ctrl.last_outputs])
                if progress is not None:
                    progress(i)
                end = check(i, o[0], o[1], o[2], x0, y0)
                if end is not None:
                    reason, n = end, i
                    break
        feet_down = as_array(contacts, len(world.contact_names)) if feet is not None else None
        result, descriptors, obs, positions = self.score(path, readings, reason, ctrl.driven_index, feet_down)
        tr = None
        if extra is not None:
            n_servo = len(world.servos)
            more = [obs[:, n_servo:]] + ([feet_down] if feet_down is not None else []) + [extra[: n + 1]]
            tr = self._trace(positions, obs[:, :n_servo], np.hstack(more))
        return result, descriptors, tr

    def score(self, path: list, readings: list, reason: str, driven: np.ndarray, contacts: np.ndarray | None = None
              ) -> tuple[fit.FitnessResult, list[float] | None, np.ndarray, np.ndarray]:
        """The fitness and the behaviour descriptors (None without any) of frames as
        `RobotWorld.sense` read them (positions and readings, frame 0 first), with their observation rows and positions as arrays; ``driven``: the indices of
        the servos the controller drove (alpha integrates their movement); ``contacts``: the
        feet's contacts per frame on a robot without touch sensors (`RobotWorld.contacts`).

        Raises:
            SimulationError: a servo angle went non-finite.
        """
        world, exp = self.world, self.experiment
        obs = world.observations(readings)  # per frame: every servo angle, accelerometer, gyroscope, touch
        angles, positions = obs[:, : len(world.servos)], as_array(path, 3)
        at = len(world.servos) + len(IMU)
        touch = obs[:, at : at + len(world.touch_names)] if world.touch_names else contacts
        record = fit.Record(positions, angles, world.knees, driven, reason, exp.simulation.frame_s, touch, self.schedule)
        result = self.fitness(record)
        if not math.isfinite(result.fitness):
            raise SimulationError("non-finite fitness (a servo angle went non-finite)")
        return result, None if self.describer is None else self.describer(record), obs, positions

    def _trace(self, positions, angles, extra) -> Trace:
        exp, frame_s = self.experiment, self.experiment.simulation.frame_s
        frames = np.arange(len(positions), dtype=np.float64)
        columns = ["frame", "time", "x", "y", "z", *self.world.servos]
        columns += [*IMU, *self.world.touch_names, *self.world.force_names, *self.world.contact_names]
        columns += [f"in_{n}" for n in exp.controller.inputs] + [f"out_{n}" for n in exp.controller.outputs]
        rows = np.column_stack([frames, frames * frame_s, positions, np.degrees(angles), extra])
        return Trace(columns, rows)

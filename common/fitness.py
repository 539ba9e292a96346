"""Provides the fitness functions F1-F5 and the termination criteria (seed 002, 3.2.3, 5.2, B.1).

``fitness = w1*alpha + w2*beta + w3*delta + w4*Delta + w5*tau`` over a trace of N frames:

- ``Delta``: integrated distance on the ground plane, frame by frame (F1-F4); F5 sums it over
  samples taken every half second, each measured from the previous sample (the fix of 5.2.2);
  "as-run" (``fitness.delta``) sums what the seed's code summed: every half second, the step of
  that one frame (5.2.2: "taken in intervals of half a second, but measured only to the last
  frame"), about a sixteenth of the formula's;
- ``delta = |p_N - p_0| - P * 0.74`` (the seed's penalty constant), ``tau = ln(N)``;
- ``beta = 1`` when the knees move in each of six equal time pieces by more than 0.25 degrees
  (integrated, both knees together), then ``alpha = max(0, N (300 - (A - 1.5)) / (300 * 640))``
  with A the integrated movement of the network-driven servos in radians; otherwise both are 0.

Termination: (1) the robot's position falls below h_min, (2) from ``cod_start_s`` on the robot is
inside the circle-of-death around its start (radius ``cod_speed * t``), (3) the frame limit.
(1) and (2) set the penalty P = 1. Everything here is pure numpy over recorded arrays.

`FITNESSES` is the registry of ``fitness.version``: a fitness is computed from an evaluation's
`Record` and returns its components, among them ``fitness``, what a single-objective strategy
maximises (a fitness with several objectives names them in ``objectives``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np

from . import plugins
from .settings import choice, spec

WEIGHTS = {
    "F1": (2.0, 2.0, 3.0, 15.0, 1.4),
    "F2": (2.0, 4.0, 3.5, 19.25, 1.4),
    "F3": (2.0, 4.0, 3.5, 19.25, 1.4),
    "F4": (2.0, 4.0, 3.5, 19.25, 1.4),
    "F5": (2.0, 4.0, 3.5, 19.25, 1.4),
}
PENALTY_M = 0.74  # "twice the robot's initial height" in the seed; kept as the seed's number
KNEE_PIECES = 6
KNEE_MIN_DEG = 0.25
F5_SAMPLE_S = 0.5
MAX_SPEED_M_S = 10.0  # no robot here moves its torso this fast on average: the bounds of the fitnesses assume it

TIME_LIMIT = "time limit"
FELL = "fell below h_min"
COD = "circle-of-death"


@dataclass(frozen=True)
class Termination:
    """The per-frame termination test of one experiment."""

    h_min: float
    cod_speed: float
    cod_start_s: float
    frame_s: float
    frames: int

    def check(self, frame: int, x: float, y: float, z: float, x0: float, y0: float) -> str | None:
        """Why the evaluation ends after ``frame`` (1-based) with the robot at (x, y, z), or None."""
        if z < self.h_min:
            return FELL
        t = frame * self.frame_s
        if self.cod_speed > 0.0 and t >= self.cod_start_s - 1e-12:
            if math.hypot(x - x0, y - y0) < self.cod_speed * t:
                return COD
        if frame >= self.frames:
            return TIME_LIMIT
        return None


@dataclass(frozen=True)
class FitnessResult:
    """The fitness and every component (a result carries them, not only the sum)."""

    fitness: float
    alpha: float
    beta: float
    delta: float
    Delta: float
    tau: float
    N: int
    P: int
    reason: str

    def to_dict(self) -> dict[str, float | int | str]:
        return asdict(self)

    def text(self) -> str:
        """The components in one line (replays print it)."""
        return (f"alpha {self.alpha:.4g}  beta {self.beta:g}  delta {self.delta:.4g} m  Delta {self.Delta:.4g} m  "
                f"tau {self.tau:.4g}  N {self.N}  P {self.P}")


@dataclass(frozen=True)
class Record:
    """What an evaluation recorded, for a fitness to score (frame 0, the start, first).

    Attributes:
        positions: (N + 1, 3) the robot's position (its base link frame's origin), m.
        angles: (N + 1, servos) every servo's angle, rad, in the robot's order.
        knees: indices of the servos the robot calls knees.
        driven: indices of the servos the controller drove.
        reason: why it ended (`TIME_LIMIT`, `FELL`, `COD`).
        frame_s: the frame period.
        touch: (N + 1, legs) the robot's touch sensors (1: on the ground), or None without them.
        schedule: the stimulus the controller was given (a `rhythm.Schedule`), or None.
    """

    positions: np.ndarray
    angles: np.ndarray
    knees: np.ndarray
    driven: np.ndarray
    reason: str
    frame_s: float
    touch: np.ndarray | None = None
    schedule: Any = None


class Result(Protocol):
    """A fitness's result: ``fitness`` (maximised), ``reason``, ``N`` and every component."""

    fitness: float
    reason: str
    N: int

    def to_dict(self) -> dict[str, float | int | str]: ...

    def text(self) -> str: ...


class Fitness(Protocol):
    objectives: tuple[str, ...]  # the components a multi-objective strategy reads ("fitness" first)
    # Optional: reads_contacts = True asks the evaluation to record the feet's contacts on a robot
    # without touch sensors (a query a frame); `Record.touch` then holds them.
    # Optional: bounds(frames, frame_s) -> (lowest, highest) fitness an evaluation of that many
    # frames can make (the torso at most MAX_SPEED_M_S); the server refuses a result outside them.
    # Optional: settings, a dataclass of `settings.spec` fields: this version's own [fitness] keys
    # (read as ``exp.fitness.settings``); configured(exp, robot) -> the fitness with them.

    def __call__(self, record: Record) -> Result: ...


def _reach(frames: int, frame_s: float) -> float:
    """The farthest the torso can get from the start in an evaluation (m)."""
    return MAX_SPEED_M_S * frames * frame_s


@dataclass(frozen=True)
class DeltaSettings:
    """The [fitness] key of F1-F4 (F5 samples its own distance)."""

    delta: str = spec("formula", choice("formula", "as-run"),
                      "F1-F4's integrated distance Delta: every frame's step ('formula'), or the seed's code: "
                      "every half second the step of that frame alone ('as-run', about 1/16)")


class SeedFitness:
    """F1-F5 of seed 002 (`score`), Delta summed as ``delta`` says ("formula" or "as-run")."""

    objectives = ("fitness",)

    def __init__(self, version: str, delta: str = "formula"):
        self.version, self.delta = version, delta
        self.settings = DeltaSettings if version in ("F1", "F2", "F3", "F4") else None

    def configured(self, exp: Any, robot: Any) -> SeedFitness:
        """This fitness with an experiment's [fitness] settings."""
        delta = exp.fitness.settings.delta if exp.fitness.settings is not None else "formula"
        return self if delta == self.delta else SeedFitness(self.version, delta)

    def bounds(self, frames: int, frame_s: float) -> tuple[float, float]:
        """alpha <= N (300 + 1.5) / (300 * 640), beta <= 1, delta and Delta within the reach, tau = ln N."""
        w1, w2, w3, w4, w5 = WEIGHTS[self.version]
        reach = _reach(frames, frame_s)
        return (-w3 * PENALTY_M,
                w1 * frames * 301.5 / (300 * 640) + w2 + (w3 + w4) * reach + w5 * math.log(max(frames, 1)))

    def __call__(self, record: Record) -> FitnessResult:
        return score(self.version, record.positions, np.degrees(record.angles[:, record.knees]),
                     record.angles[:, record.driven], record.reason, record.frame_s, self.delta)


@dataclass(frozen=True)
class RhythmResult:
    """Seed 003's fitness of one evaluation: F and its terms, each leg's footstrikes."""

    fitness: float
    f_r: float
    f_e: float
    f_m: float
    footstrikes: tuple[int, ...]
    N: int
    reason: str

    def to_dict(self) -> dict[str, float | int | str]:
        return {"fitness": self.fitness, "f_r": self.f_r, "f_e": self.f_e, "f_m": self.f_m,
                **{f"steps_{k}": n for k, n in enumerate(self.footstrikes)}, "N": self.N, "reason": self.reason}

    def text(self) -> str:
        return (f"F {self.fitness:.4g}  f_r {self.f_r:.4g}  f_e {self.f_e:.4g}  f_m {self.f_m:.4g}  "
                f"footstrikes {', '.join(map(str, self.footstrikes))}  N {self.N}")


class RhythmFitness:
    """Seed 003's F = f_r f_e f_m (Eq. 2), or f_r f_e without movement (Eq. 3; `common.rhythm`),
    over the controller's schedule; the tracked leg is the robot's first touch sensor."""

    objectives = ("fitness", "f_r", "f_e", "f_m")

    def __init__(self, movement: bool):
        self.movement = movement

    def __call__(self, record: Record) -> RhythmResult:
        from . import rhythm

        if record.touch is None or record.schedule is None:
            raise ValueError("the rhythm fitness needs a robot with touch sensors and a metronome controller")
        t = rhythm.terms(record.schedule, record.touch, np.asarray(record.positions)[:, :2])
        total = t.f_r * t.f_e * (t.f_m if self.movement else 1.0)
        return RhythmResult(total, t.f_r, t.f_e, t.f_m, t.footstrikes, len(record.positions) - 1, record.reason)


@dataclass(frozen=True)
class DistanceResult:
    """Seed 001's fitness: the distance walked along the start heading (+x), m."""

    fitness: float
    sideways: float
    N: int
    reason: str

    def to_dict(self) -> dict[str, float | int | str]:
        return {"fitness": self.fitness, "distance": self.fitness, "sideways": self.sideways, "N": self.N,
                "reason": self.reason}

    def text(self) -> str:
        return f"distance {self.fitness:.4g} m  sideways {self.sideways:.3g} m  N {self.N}"


class DistanceFitness:
    """The distance walked in one direction in the evaluation's time (seed 001, section 4): the
    displacement along the start heading; a fall (h_min) ends the evaluation with the distance
    walked until then."""

    objectives = ("fitness",)

    def bounds(self, frames: int, frame_s: float) -> tuple[float, float]:
        reach = _reach(frames, frame_s)
        return -reach, reach

    def __call__(self, record: Record) -> DistanceResult:
        xy = np.asarray(record.positions)[:, :2]
        return DistanceResult(float(xy[-1, 0] - xy[0, 0]), float(xy[-1, 1] - xy[0, 1]), len(xy) - 1, record.reason)


@dataclass(frozen=True)
class UprightResult:
    """A fitness paid per second upright, with distance and steps (`UprightFitness`)."""

    fitness: float
    upright_s: float
    distance: float
    steps: tuple[int, ...]
    N: int
    P: int
    reason: str

    def to_dict(self) -> dict[str, float | int | str]:
        return {"fitness": self.fitness, "upright_s": self.upright_s, "distance": self.distance,
                **{f"steps_{k}": n for k, n in enumerate(self.steps)}, "N": self.N, "P": self.P, "reason": self.reason}

    def text(self) -> str:
        return (f"upright {self.upright_s:.4g} s  distance {self.distance:.4g} m  steps "
                f"{', '.join(map(str, self.steps)) or '-'}  N {self.N}  P {self.P}")


class UprightFitness:
    """Survival paid per second, with a fall ending the evaluation (the form of the common humanoid
    benchmarks): ``fitness = upright_s + distance_w * (|p_N - p_0| - P * 0.74) + step_w * steps``.
    ``upright_s`` is the simulated time before the evaluation ended, ``|p_N - p_0|`` the distance
    from the start on the ground plane (any direction, as the seed's delta), P the seed's penalty
    for an early end, and ``steps`` the fewest steps of any foot (`gait.steps`: lifted while the
    others carry the robot), so that only feet stepping in turn earn it. A still robot earns 1 a
    second; a lunge of 1 m falling at 2 s, 2 + distance_w * 0.26.

    ``upright``: distance_w 10, step_w 0 (a walk of 4.62 m in 20 s is worth 66, standing 20).
    ``stepping``: distance_w 0, step_w 1 (standing and stepping in place, the first stage of an
    incremental evolution: the seed's future work, 6.1). ``upright-far``: distance_w 30 (a metre
    outweighs 30 s up); ``upright-step``: distance_w 10, step_w 1 (a shuffle earns more by lifting
    its feet)."""

    objectives = ("fitness",)
    reads_contacts = True  # the evaluation records the feet's contacts for it (`Record.touch`)

    def __init__(self, distance_w: float, step_w: float):
        self.distance_w, self.step_w = distance_w, step_w

    def bounds(self, frames: int, frame_s: float) -> tuple[float, float]:
        """Up the whole time, as far as the reach, a step every 0.1 s (a foot is lifted that long at least)."""
        t = frames * frame_s
        return -self.distance_w * PENALTY_M, t + self.distance_w * _reach(frames, frame_s) + self.step_w * t / 0.1

    def __call__(self, record: Record) -> UprightResult:
        from .gait import steps

        n, penalty, distance = _travel(record)
        feet = steps(record.touch, record.frame_s) if record.touch is not None else ()
        if self.step_w and not feet:
            raise ValueError("the stepping fitness needs a robot whose feet report their contacts")
        upright_s = n * record.frame_s
        total = upright_s + self.distance_w * (distance - penalty * PENALTY_M) + self.step_w * min(feet, default=0)
        return UprightResult(total, upright_s, distance, feet, n, penalty, record.reason)


def _travel(record: Record) -> tuple[int, int, float]:
    """Frames run, the seed's penalty flag P (the evaluation ended early) and the distance from the
    start on the ground plane (m)."""
    xy = np.asarray(record.positions, dtype=np.float64)[:, :2]
    return len(xy) - 1, 0 if record.reason == TIME_LIMIT else 1, float(np.hypot(*(xy[-1] - xy[0])))


@dataclass(frozen=True)
class ImitationResult:
    """How closely an evaluation followed a teacher's joint trajectories (`ImitationFitness`)."""

    fitness: float
    imitation: float  # the mean per-frame match while up, in [0, 1]
    upright_s: float
    distance: float
    N: int
    P: int
    reason: str

    def to_dict(self) -> dict[str, float | int | str]:
        return asdict(self)

    def text(self) -> str:
        return (f"imitation {self.imitation:.4g}  upright {self.upright_s:.4g} s  distance {self.distance:.4g} m  "
                f"N {self.N}  P {self.P}")


IMITATION_SIGMA_DEG = 10.0


class ImitationFitness:
    """The walking engine as a teacher: each frame up pays ``exp(-(e / sigma)^2)`` seconds, e the
    root mean square (over the driven servos) of the servo angles' distance from the ROBOTIS
    gait's targets for that frame (its default gait, 20 mm steps, played around the experiment's
    initial pose: the engine's legs start in the walk-ready pose, its shoulders swing around the
    experiment's arms); plus ``distance_w * (|p_N - p_0| - P * 0.74)`` as `UprightFitness`
    (``imitation``: 0; ``imitation-walk``: 10, the teacher's 1.9 m walk worth 39, standing 9). A
    network that follows the gait walks (the fidelity gate: 1.4 m and more with E16's servos);
    one that stands in the pose scores about a third of one that follows. The teacher's
    trajectories are made by `configured` for an experiment's servos and frames."""

    objectives = ("fitness",)

    def __init__(self, distance_w: float, sigma_deg: float = IMITATION_SIGMA_DEG, reference: np.ndarray | None = None,
                 per_servo: bool = False):
        """``per_servo``: the match is the mean of each servo's own ``exp(-(e_i / sigma)^2)``
        (imitation-servo, screened) instead of one over their root mean square."""
        self.distance_w, self.sigma = distance_w, math.radians(sigma_deg)
        self.reference = reference  # (frames, driven servos) the angles the teacher's targets give, rad
        self.per_servo = per_servo

    def configured(self, exp: Any, robot: Any) -> ImitationFitness:
        """This fitness with the teacher's trajectories (`teacher_targets`) for an experiment's
        driven servos, frames and initial pose on a robot (its `RobotInfo`)."""
        from .robot_info import CPG

        pose = robot.initial_pose(exp.robot.legs, exp.robot.arms)
        servos = tuple(n for n in exp.controller.outputs if n != CPG)
        targets = teacher_targets(pose, servos, exp.simulation.frames, exp.simulation.frame_s, robot.name)
        angles = servo_follow(targets, [pose[n] for n in servos], exp.simulation)
        return ImitationFitness(self.distance_w, math.degrees(self.sigma), angles, self.per_servo)

    def bounds(self, frames: int, frame_s: float) -> tuple[float, float]:
        """A perfect match the whole time, as far as the reach."""
        return -self.distance_w * PENALTY_M, frames * frame_s + self.distance_w * _reach(frames, frame_s)

    def __call__(self, record: Record) -> ImitationResult:
        if self.reference is None:
            raise ValueError("the imitation fitness needs the teacher's trajectories (fitness_for with the robot)")
        n, penalty, distance = _travel(record)
        angles = np.asarray(record.angles)[1:, record.driven]  # after frame k, the target given before it
        if self.per_servo:
            match = np.exp(-(((angles - self.reference[:n]) / self.sigma) ** 2)).mean(axis=1)
        else:
            error = np.sqrt(np.mean((angles - self.reference[:n]) ** 2, axis=1))
            match = np.exp(-((error / self.sigma) ** 2))
        total = float(match.sum()) * record.frame_s + self.distance_w * (distance - penalty * PENALTY_M)
        return ImitationResult(total, float(match.mean()), n * record.frame_s, distance, n, penalty, record.reason)


def teacher_targets(pose: dict[str, float], servos: tuple[str, ...], frames: int, frame_s: float,
                    body_name: str) -> np.ndarray:
    """The ROBOTIS gait's targets (its default parameters), frame by frame, for ``servos``, each
    as its angle in ``pose`` plus the engine's move from its own first angle; (frames, servos), rad."""
    from . import walking_engine

    body = walking_engine.BODIES[body_name]
    engine = walking_engine.WalkingEngine(walking_engine.GaitParameters(), body)
    ticks = max(1, int(round(frame_s * 1000.0 / body.tick_ms)))
    at = [body.joints.index(n) for n in servos]
    rows = []
    for _ in range(frames):
        for _ in range(ticks):
            angles = engine.tick()
        rows.append([angles[i] for i in at])
    start = walking_engine.WalkingEngine(walking_engine.GaitParameters(), body).tick()
    first = np.array([start[i] for i in at])
    return np.array(rows) - first + np.array([pose[n] for n in servos])


def servo_follow(targets: np.ndarray, start: np.ndarray, settings: Any) -> np.ndarray:
    """The angles unloaded servos reach after each frame, given a frame's targets before it: the
    simulation's servo law (`worker.simulation`: velocity = gain x error within the speed and
    acceleration limits) stepped as the physics steps; (frames, servos)."""
    dt = settings.frame_s / settings.substeps
    dv = settings.servo_acceleration * dt if settings.servo_acceleration > 0.0 else math.inf
    q, v = np.array(start, dtype=np.float64), np.zeros(len(start))
    out = np.empty_like(np.asarray(targets, dtype=np.float64))
    for k, target in enumerate(targets):
        for _ in range(settings.substeps):
            u = np.clip(settings.servo_gain * (target - q), -settings.servo_max_velocity, settings.servo_max_velocity)
            v = np.clip(u, v - dv, v + dv)
            q = q + v * dt
        out[k] = q
    return out


FITNESSES: plugins.Registry[Fitness] = plugins.Registry("fitness.version", {v: SeedFitness(v) for v in WEIGHTS})
FITNESSES["upright"] = UprightFitness(distance_w=10.0, step_w=0.0)
FITNESSES["stepping"] = UprightFitness(distance_w=0.0, step_w=1.0)
FITNESSES["upright-far"] = UprightFitness(distance_w=30.0, step_w=0.0)
FITNESSES["upright-step"] = UprightFitness(distance_w=10.0, step_w=1.0)
FITNESSES["imitation"] = ImitationFitness(distance_w=0.0)
FITNESSES["imitation-walk"] = ImitationFitness(distance_w=10.0)
FITNESSES["imitation-servo"] = ImitationFitness(distance_w=0.0, per_servo=True)
FITNESSES["imitation-servo-walk"] = ImitationFitness(distance_w=10.0, per_servo=True)
FITNESSES["distance"] = DistanceFitness()
FITNESSES["rhythm"] = RhythmFitness(movement=True)
FITNESSES["rhythm-no-move"] = RhythmFitness(movement=False)


def fitness_for(exp: Any, robot: Any) -> Fitness:
    """The fitness an experiment names, with its settings (a fitness that has any takes them by
    ``configured(experiment, robot)``, the robot its `RobotInfo`)."""
    function = FITNESSES.lookup(exp.fitness.version)
    configured = getattr(function, "configured", None)
    return configured(exp, robot) if configured is not None else function


def integrated_distance(xy: np.ndarray) -> float:
    """Sum of the frame-to-frame steps on the ground plane (F1-F4)."""
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))


def _sample_frames(n: int, frame_s: float, sample_s: float) -> list[int]:
    """The first frame at or after each multiple of ``sample_s`` seconds, up to frame n."""
    marks, k = [], 1
    while (frame := math.ceil(k * sample_s / frame_s - 1e-9)) <= n:
        marks.append(frame)
        k += 1
    return marks


def sampled_distance(xy: np.ndarray, frame_s: float, sample_s: float = F5_SAMPLE_S) -> float:
    """Sum of the steps between samples taken every ``sample_s`` seconds, and to the last frame (F5)."""
    n = len(xy) - 1
    marks = [0, *_sample_frames(n, frame_s, sample_s)]
    if marks[-1] != n:
        marks.append(n)
    return integrated_distance(xy[marks])


def as_run_distance(xy: np.ndarray, frame_s: float, sample_s: float = F5_SAMPLE_S) -> float:
    """Delta as the seed's code summed it: every ``sample_s`` seconds, the step of that frame alone."""
    marks = np.array(_sample_frames(len(xy) - 1, frame_s, sample_s), dtype=np.intp)
    return float(np.sum(np.hypot(*(xy[marks] - xy[marks - 1]).T))) if len(marks) else 0.0


def knee_reward(knees_deg: np.ndarray, driven_rad: np.ndarray, n: int) -> tuple[float, float]:
    """(alpha, beta) of appendix B.1 for N = n frames.

    Args:
        knees_deg: (n + 1, k) knee angles in degrees, frame 0 first.
        driven_rad: (n + 1, s) angles of the network-driven servos in radians.
    """
    steps = np.abs(np.diff(knees_deg, axis=0)).sum(axis=1)
    pieces = np.array_split(steps, KNEE_PIECES)
    if not all(piece.size and piece.sum() > KNEE_MIN_DEG for piece in pieces):
        return 0.0, 0.0
    effort = float(np.abs(np.diff(driven_rad, axis=0)).sum())
    alpha = max(0.0, n * (300.0 - (effort - 1.5)) / (300.0 * 640.0))
    return alpha, 1.0


def score(
    version: str,
    positions: np.ndarray,
    knees_deg: np.ndarray,
    driven_rad: np.ndarray,
    reason: str,
    frame_s: float,
    delta_sum: str = "formula",
) -> FitnessResult:
    """The fitness of one evaluation.

    Args:
        version: "F1" ... "F5".
        positions: (N + 1, 2 or 3) robot positions in metres, frame 0 (the start) first; only x, y count.
        knees_deg: (N + 1, k) knee angles in degrees.
        driven_rad: (N + 1, s) network-driven servo angles in radians.
        reason: the termination reason (`TIME_LIMIT`, `FELL` or `COD`).
        frame_s: the frame period (F5's half-second samples).
        delta_sum: F1-F4's Delta by the "formula" (every frame) or "as-run" (the seed's code).
    """
    w = WEIGHTS[version]
    xy = np.asarray(positions, dtype=np.float64)[:, :2]
    n = len(xy) - 1
    if n < 1:
        raise ValueError("a trace needs at least one frame after the start")
    penalty = 0 if reason == TIME_LIMIT else 1
    if version == "F5":
        Delta = sampled_distance(xy, frame_s)
    else:
        Delta = as_run_distance(xy, frame_s) if delta_sum == "as-run" else integrated_distance(xy)
    delta = float(np.hypot(*(xy[-1] - xy[0]))) - penalty * PENALTY_M
    tau = math.log(n)
    alpha, beta = knee_reward(np.asarray(knees_deg, float), np.asarray(driven_rad, float), n)
    total = w[0] * alpha + w[1] * beta + w[2] * delta + w[3] * Delta + w[4] * tau
    return FitnessResult(total, alpha, beta, delta, Delta, tau, n, penalty, reason)


def aggregate(results: list[FitnessResult], how: str) -> float:
    """Fitness over several slopes: their mean or their minimum."""
    values = [r.fitness for r in results]
    return float(np.mean(values)) if how == "mean" else float(min(values))

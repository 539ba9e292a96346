"""Provides `RobotInfo`: what the pure core needs to know about a robot, as plain data.

The experiment validator checks sensor and servo names against it, and the controller scales
inputs and maps outputs with it. The robot packages under ``robots/`` fill it in from their
figure tables; nothing here touches a simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping, Protocol

# Controller input/output name of the CPG: an input neuron fed with sin(frame * 0.1 + o_sinus)
# and an output neuron giving o_sinus (seed 002, section 3.6.2).
CPG = "cpg"


@dataclass(frozen=True)
class RobotInfo:
    """A robot's servos, sensors and named poses.

    Attributes:
        name: the name experiments use (``[robot] name``).
        servos: servo names in model order.
        servo_range: servo name -> (lower, upper) limit in rad; also the input scaling of its angle.
        sensors: non-servo sensor name -> (low, high) range mapped onto [-1, 1] for the network.
        leg_poses: leg pose name -> servo angles.
        arm_poses: arm pose name -> servo angles.
        base_pose: angles of every servo; poses override it.
    """

    name: str
    servos: tuple[str, ...]
    servo_range: Mapping[str, tuple[float, float]]
    sensors: Mapping[str, tuple[float, float]]
    leg_poses: Mapping[str, Mapping[str, float]]
    arm_poses: Mapping[str, Mapping[str, float]]
    base_pose: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("servo_range", "sensors", "leg_poses", "arm_poses", "base_pose"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))

    @property
    def input_names(self) -> tuple[str, ...]:
        return (*self.servos, *self.sensors, CPG)

    @property
    def output_names(self) -> tuple[str, ...]:
        return (*self.servos, CPG)

    def initial_pose(self, legs: str, arms: str) -> dict[str, float]:
        """Angles of every servo at the start of an evaluation."""
        pose = dict(self.base_pose)
        pose.update(self.leg_poses[legs])
        pose.update(self.arm_poses[arms])
        return pose

    def input_range(self, name: str) -> tuple[float, float]:
        if name in self.servo_range:
            return self.servo_range[name]
        if name == CPG:
            return (-1.0, 1.0)
        return self.sensors[name]


class RobotModel(Protocol):
    """A robot as the simulation, the fitness and the gait analysis read it. Implementations
    live in ``robots/`` and are registered in ``robots.ROBOTS`` by their ``info.name``."""

    info: RobotInfo
    knees: tuple[str, ...]  # servos whose movement the seed's fitness rewards (F1-F5's alpha and beta)
    legs: tuple[str, ...]  # servos the gait analysis reads (those the controller drives)
    feet: tuple[str, ...]  # links whose soles are levelled on the ground when the robot is placed
    max_torque: Mapping[str, float]  # N m, per servo
    accelerometer: tuple[float, float, float]  # the IMU's accelerometer in the base link's frame, m

    def urdf(self, fixed: Mapping[str, float]) -> str:
        """The model as URDF text; the servos in ``fixed`` are rigid at that angle."""

    # Optional: touch sensors, (sensor name, link name) pairs: 1 while the link touches the
    # ground, else 0 (read after the IMU; their names are also in ``info.sensors``).
    # touch: tuple[tuple[str, str], ...]
    # Optional: contacts, (name, link name) pairs: the links whose contact with the ground a
    # fitness or a trace reads (1 or 0 a frame) on a robot that has no such sensors.
    # contacts: tuple[tuple[str, str], ...]

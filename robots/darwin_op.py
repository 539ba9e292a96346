"""Provides the DARwIn-OP's servos, sensors and poses, read from its figure table.

``darwin-op-figures.json`` holds public figures of the robot (masses, link offsets, joint limits,
poses; see ``../shared/robots/darwin-op-figures.md`` for their sources and frames). The URDF
generator (`urdf_gen`) and the evaluation both read them through this module.
"""

from __future__ import annotations

import json
import math
from functools import cached_property, lru_cache
from importlib import resources
from typing import Any, Mapping

from evofarm.common.robot_info import RobotInfo

NAME = "darwin-op"
FIGURES_FILE = "darwin-op-figures.json"
URDF_FILE = "darwin-op.urdf"
KNEES = ("LegLowerR", "LegLowerL")
FEET = ("FootR", "FootL")

# Input scaling of the IMU: the Webots model's sensor ranges (figures' "reading" fields):
# accelerometer +-4 g, gyroscope +-27.925 rad/s, both mapped onto [-1, 1].
ACCEL_RANGE = 4 * 9.81
GYRO_RANGE = 27.925


def urdf_path():
    """Path of the generated URDF inside the installed package."""
    return resources.files(__package__).joinpath(URDF_FILE)


@lru_cache(maxsize=1)
def figures() -> dict[str, Any]:
    """The figure table as plain data."""
    return json.loads(resources.files(__package__).joinpath(FIGURES_FILE).read_text())


def _arm_poses(fig: dict[str, Any]) -> dict[str, dict[str, float]]:
    joints = fig["joints"]
    walk = fig["standing_pose"]["walk_ready"]["angles"]
    bent = {j: walk[j] for j in ("ShoulderR", "ShoulderL", "ArmUpperR", "ArmUpperL", "ArmLowerR", "ArmLowerL")}
    # Straight: upper arms hanging along the body (at zero they are abducted 45 deg; the roll
    # limits stop at about 39 deg), elbows straight (at zero they are bent 90 deg), no pitch.
    roll = min(math.pi / 4, -joints["ArmUpperR"]["lower"], joints["ArmUpperL"]["upper"])
    straight = {
        "ShoulderR": 0.0, "ShoulderL": 0.0,
        "ArmUpperR": -roll, "ArmUpperL": roll,
        "ArmLowerR": -math.pi / 2, "ArmLowerL": math.pi / 2,
    }
    return {"straight": straight, "bent": bent}


@lru_cache(maxsize=1)
def info() -> RobotInfo:
    """The DARwIn-OP as the pure core sees it."""
    fig = figures()
    joints = fig["joints"]
    sensors = {f"accel_{a}": (-ACCEL_RANGE, ACCEL_RANGE) for a in "xyz"}
    sensors.update({f"gyro_{a}": (-GYRO_RANGE, GYRO_RANGE) for a in "xyz"})
    walk = dict(fig["standing_pose"]["walk_ready"]["angles"])
    legs = {k: v for k, v in walk.items() if not k.startswith(("Shoulder", "Arm", "Neck", "Head"))}
    return RobotInfo(
        name=NAME,
        servos=tuple(joints),
        servo_range={j: (v["lower"], v["upper"]) for j, v in joints.items()},
        sensors=sensors,
        leg_poses={"walk-ready": legs},
        arm_poses=_arm_poses(fig),
        base_pose=walk,
    )


class DarwinOP:
    """The DARwIn-OP as the simulation reads it (`evofarm.common.robot_info.RobotModel`)."""

    knees = KNEES
    feet = FEET
    # The soles' contact with the ground, for fitnesses and traces: the robot has no such sensor.
    contacts = (("contact_FootR", "foot_r"), ("contact_FootL", "foot_l"))

    @property
    def info(self) -> RobotInfo:
        return info()

    @cached_property
    def legs(self) -> tuple[str, ...]:
        return tuple(n for n in info().servos if n.startswith(("Leg", "Ankle", "PelvY")))

    @cached_property
    def max_torque(self) -> Mapping[str, float]:
        return {name: joint["max_torque"] for name, joint in figures()["joints"].items()}

    @cached_property
    def accelerometer(self) -> tuple[float, float, float]:
        return tuple(figures()["sensors"]["accelerometer"]["xyz"])

    def urdf(self, fixed: Mapping[str, float]) -> str:
        if not fixed:
            return urdf_path().read_text()  # the committed file, generated from the same figures
        from .urdf_gen import generate

        return generate(fixed=dict(fixed))


MODEL = DarwinOP()

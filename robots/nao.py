"""Provides the NAO of seed 000, as the RoboCup 3D league's simulator builds it from primitives
(the public SimSpark model's boxes, sphere, masses, offsets and limits; ../shared/systems/
seed-000-nao.md): 22 hinges, 4.61 kg, a torso IMU and a force sensor under each foot.

Frames: x forward, y left, z up (SimSpark's x is lateral: its offsets are turned onto these).
Decisions where the figures are silent: the arms' sizes (boxes of 0.07-0.09 m with SimSpark's
masses) and the head's neck link; the knee joint 0.06 m below the thigh's centre; servo torques
(legs 10 N m, arms and head 5 N m); signs such that the seed's crouched stand (hip pitch
-0.525, knee +1.05, ankle pitch -0.525 rad) bends the knees forward with level feet (SimSpark's
knee, hip and ankle pitch signs are the opposite). The hip yaw-pitch axes are SimSpark's
(-0.7071, 0, +-0.7071) turned onto these frames: (0, +-0.7071, 0.7071).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

from evofarm.common.robot_info import RobotInfo

from .darwin_op import ACCEL_RANGE, GYRO_RANGE
from .primitives import box_link, hinge_range, sphere_link

NAME = "nao"
DEG = math.pi / 180
MAX_SPEED = 351.77 * DEG  # rad/s
LEG = ("HipYawPitch", "HipRoll", "HipPitch", "KneePitch", "AnklePitch", "AnkleRoll")
ARM = ("ShoulderPitch", "ShoulderRoll", "ElbowYaw", "ElbowRoll")
SERVOS = ("HeadYaw", "HeadPitch", *(f"L{j}" for j in ARM), *(f"R{j}" for j in ARM),
          *(f"L{j}" for j in LEG), *(f"R{j}" for j in LEG))


def _limits() -> dict[str, tuple[float, float]]:
    deg = {"HeadYaw": (-120, 120), "HeadPitch": (-45, 45)}
    for side, s in (("L", 1), ("R", -1)):
        deg |= {f"{side}ShoulderPitch": (-120, 120), f"{side}ShoulderRoll": (-95, 1) if s < 0 else (-1, 95),
                f"{side}ElbowYaw": (-120, 120), f"{side}ElbowRoll": (-1, 90) if s < 0 else (-90, 1),
                f"{side}HipYawPitch": (-90, 1), f"{side}HipRoll": (-25, 45) if s > 0 else (-45, 25),
                f"{side}HipPitch": (-100, 25), f"{side}KneePitch": (-1, 130), f"{side}AnklePitch": (-75, 45),
                f"{side}AnkleRoll": (-25, 45) if s > 0 else (-45, 25)}
    return {k: (lo * DEG, hi * DEG) for k, (lo, hi) in deg.items()}


LIMITS = _limits()
TORQUE = {s: (10.0 if any(j in s for j in LEG) else 5.0) for s in SERVOS}
CROUCH = {"HipYawPitch": 0.0, "HipRoll": -0.001, "HipPitch": -0.525, "KneePitch": 1.05, "AnklePitch": -0.525,
          "AnkleRoll": 0.001}
IMU = {f"accel_{a}": (-ACCEL_RANGE, ACCEL_RANGE) for a in "xyz"} | {f"gyro_{a}": (-GYRO_RANGE, GYRO_RANGE) for a in "xyz"}


@dataclass
class Nao:
    info: RobotInfo = field(init=False)
    knees: tuple[str, ...] = ("LKneePitch", "RKneePitch")
    legs: tuple[str, ...] = tuple(f"{s}{j}" for s in "LR" for j in LEG)
    feet: tuple[str, ...] = ("LAnkleRoll", "RAnkleRoll")
    accelerometer: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force: tuple[tuple[str, str], ...] = (("force_L", "foot_L"), ("force_R", "foot_R"))

    def __post_init__(self) -> None:
        zero = {s: 0.0 for s in SERVOS}
        crouch = {f"{s}{j}": v for s in "LR" for j, v in CROUCH.items()}
        sensors = dict(IMU) | {name: (0.0, 50.0) for name, _ in self.force}
        self.info = RobotInfo(name=NAME, servos=SERVOS, servo_range=LIMITS, sensors=sensors,
                              leg_poses={"crouch": crouch, "straight": {k: 0.0 for k in crouch}},
                              arm_poses={"down": {}}, base_pose=zero)

    max_torque = property(lambda self: dict(TORQUE))

    def urdf(self, fixed: Mapping[str, float]) -> str:
        def joint(name, parent, child, xyz, axis):
            lo, hi = LIMITS[name]
            return hinge_range(name, parent, child, xyz, axis, lo, hi, TORQUE[name], fixed, MAX_SPEED)

        parts = [f'<?xml version="1.0"?><robot name="{NAME}">', box_link("torso", (0.10, 0.10, 0.18), 1.2171)]
        parts += [box_link("neck", (0.02, 0.02, 0.08), 0.05, "0 0 0.04"), joint("HeadYaw", "torso", "neck", "0 0 0.09", "0 0 1"),
                  sphere_link("head", 0.065, 0.35, "0 0 0.065"), joint("HeadPitch", "neck", "head", "0 0 0.08", "0 1 0")]
        for side, s in (("L", 1.0), ("R", -1.0)):
            parts += [box_link(f"shoulder_{side}", (0.02, 0.02, 0.02), 0.07),
                      joint(f"{side}ShoulderPitch", "torso", f"shoulder_{side}", f"0 {s * 0.098} 0.075", "0 1 0"),
                      box_link(f"upperarm_{side}", (0.03, 0.03, 0.09), 0.15, "0 0 -0.045"),
                      joint(f"{side}ShoulderRoll", f"shoulder_{side}", f"upperarm_{side}", "0 0 0", "1 0 0"),
                      box_link(f"elbow_{side}", (0.02, 0.02, 0.02), 0.035),
                      joint(f"{side}ElbowYaw", f"upperarm_{side}", f"elbow_{side}", "0 0 -0.09", "0 0 1"),
                      box_link(f"lowerarm_{side}", (0.03, 0.03, 0.10), 0.2, "0 0 -0.05"),
                      joint(f"{side}ElbowRoll", f"elbow_{side}", f"lowerarm_{side}", "0 0 0", "0 1 0")]
            parts += [box_link(f"hip1_{side}", (0.01, 0.01, 0.01), 0.09),
                      joint(f"{side}HipYawPitch", "torso", f"hip1_{side}", f"-0.01 {s * 0.055} -0.115",
                            f"0 {s * 0.7071} 0.7071"),
                      box_link(f"hip2_{side}", (0.01, 0.01, 0.01), 0.125),
                      joint(f"{side}HipRoll", f"hip1_{side}", f"hip2_{side}", "0 0 0", "1 0 0"),
                      box_link(f"thigh_{side}", (0.07, 0.07, 0.14), 0.275, "0 0 -0.04"),
                      joint(f"{side}HipPitch", f"hip2_{side}", f"thigh_{side}", "0 0 0", "0 1 0"),
                      box_link(f"shank_{side}", (0.08, 0.07, 0.11), 0.225, "0 0 -0.065"),
                      joint(f"{side}KneePitch", f"thigh_{side}", f"shank_{side}", "0 0 -0.1", "0 1 0"),
                      box_link(f"ankle_{side}", (0.01, 0.01, 0.01), 0.125),
                      joint(f"{side}AnklePitch", f"shank_{side}", f"ankle_{side}", "0 0 -0.12", "0 1 0"),
                      box_link(f"foot_{side}", (0.16, 0.08, 0.02), 0.2, "0.02 0 -0.04"),
                      joint(f"{side}AnkleRoll", f"ankle_{side}", f"foot_{side}", "0 0 0", "1 0 0")]
        parts.append("</robot>")
        return "\n".join(parts)  # one element a line: PyBullet's parser fails on some one-line files of this size


MODEL = Nao()

"""Provides seed 001's spDog (section 2), generated from primitives: a front and a hind body
joined by a yaw spine servo, four hip-pitch servos, each leg a thigh and a shank bent 90 degrees
at a knee that only a stiff spring holds, a 2-DOF head held still; an IMU on the front body
(the base link) and a touch sensor on each shank.

Decisions where the seed is silent or doubtful: its printed 80 cm height does not fit a dog 75 cm
long and 20 cm wide; the body here is 0.75 m long (two 0.35 m segments and a 0.05 m spine gap),
0.20 m wide, its hips 0.22 m above the ground (thigh and shank 0.15 m each, at 45 degrees
either side of the vertical), 0.40 m high at the head. Masses: 1.5 kg per body segment, 0.15
kg per thigh and per shank, 0.3 kg head and neck: 4.5 kg. Servos: 4 N m hips and spine, the
head's 1 N m; the knee's spring is a servo holding its rest angle with 3 N m (the farm holds every
servo the controller does not drive), within +-0.3 rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

from evofarm.common.robot_info import RobotInfo

from .darwin_op import ACCEL_RANGE, GYRO_RANGE
from .primitives import box_link, capsule_link, hinge

NAME = "spdog"
BODY = (0.35, 0.20, 0.08)
GAP = 0.05
SEGMENT = 0.15  # thigh and shank
RADIUS = 0.02
LEGS = ("LF", "RF", "LH", "RH")  # the oscillators' order
HIPS = tuple(f"Hip{leg}" for leg in LEGS)
KNEES = tuple(f"Knee{leg}" for leg in LEGS)
SERVOS = ("Spine", *HIPS, *KNEES, "NeckPan", "NeckTilt")
TORQUE = {"Spine": 4.0, **{h: 4.0 for h in HIPS}, **{k: 3.0 for k in KNEES}, "NeckPan": 1.0, "NeckTilt": 1.0}
LIMIT = {"Spine": 0.5, **{h: 0.8 for h in HIPS}, **{k: 0.3 for k in KNEES}, "NeckPan": 0.5, "NeckTilt": 0.5}
IMU = {f"accel_{a}": (-ACCEL_RANGE, ACCEL_RANGE) for a in "xyz"} | {f"gyro_{a}": (-GYRO_RANGE, GYRO_RANGE) for a in "xyz"}


@dataclass
class SpDog:
    info: RobotInfo = field(init=False)
    knees: tuple[str, ...] = KNEES
    legs: tuple[str, ...] = HIPS
    feet: tuple[str, ...] = KNEES  # the joints above the shanks
    accelerometer: tuple[float, float, float] = (0.0, 0.0, 0.0)
    touch: tuple[tuple[str, str], ...] = tuple((f"touch_{leg}", f"shank_{leg}") for leg in LEGS)

    def __post_init__(self) -> None:
        zero = {s: 0.0 for s in SERVOS}
        sensors = dict(IMU) | {name: (0.0, 1.0) for name, _ in self.touch}
        self.info = RobotInfo(name=NAME, servos=SERVOS, servo_range={s: (-LIMIT[s], LIMIT[s]) for s in SERVOS},
                              sensors=sensors, leg_poses={"stand": zero}, arm_poses={"none": {}}, base_pose=zero)

    max_torque = property(lambda self: dict(TORQUE))

    def urdf(self, fixed: Mapping[str, float]) -> str:
        bx, by, bz = BODY
        d = SEGMENT * math.sqrt(0.5)  # each segment's run and drop at 45 degrees
        parts = [f'<?xml version="1.0"?><robot name="{NAME}">', box_link("front", BODY, 1.5)]
        parts.append(box_link("hind", BODY, 1.5, f"{-bx / 2} 0 0"))
        parts.append(hinge("Spine", "front", "hind", f"{-bx / 2 - GAP} 0 0", "0 0 1", LIMIT["Spine"], TORQUE["Spine"], fixed))
        parts.append(box_link("neck", (0.04, 0.04, 0.06), 0.05, "0 0 0.03"))
        parts.append(hinge("NeckPan", "front", "neck", f"{bx / 2 - 0.03} 0 {bz / 2}", "0 0 1", LIMIT["NeckPan"],
                           TORQUE["NeckPan"], fixed))
        parts.append(box_link("head", (0.10, 0.10, 0.08), 0.25, "0.03 0 0.04"))
        parts.append(hinge("NeckTilt", "neck", "head", "0 0 0.06", "0 1 0", LIMIT["NeckTilt"], TORQUE["NeckTilt"], fixed))
        for leg in LEGS:
            side = 1.0 if leg[0] == "L" else -1.0
            # Hips 5 cm in from each body's outer end (the hind body's frame is at the spine).
            body, x = ("front", bx / 2 - 0.05) if leg[1] == "F" else ("hind", -bx + 0.05)
            at = f"{x} {side * (by / 2 + RADIUS)} {-bz / 2}"
            # The thigh runs back and down, the shank forward and down: 90 degrees at the knee.
            parts.append(capsule_link(f"thigh_{leg}", RADIUS, SEGMENT, 0.15, f"{-d / 2} 0 {-d / 2}", f"0 {-math.pi / 4} 0"))
            parts.append(hinge(f"Hip{leg}", body, f"thigh_{leg}", at, "0 1 0", LIMIT[f"Hip{leg}"], TORQUE[f"Hip{leg}"], fixed))
            parts.append(capsule_link(f"shank_{leg}", RADIUS, SEGMENT, 0.15, f"{d / 2} 0 {-d / 2}", f"0 {math.pi / 4} 0"))
            parts.append(hinge(f"Knee{leg}", f"thigh_{leg}", f"shank_{leg}", f"{-d} 0 {-d}", "0 1 0", LIMIT[f"Knee{leg}"],
                               TORQUE[f"Knee{leg}"], fixed))
        parts.append("</robot>")
        return "\n".join(parts)  # one element a line: PyBullet's parser fails on some one-line files of this size


MODEL = SpDog()

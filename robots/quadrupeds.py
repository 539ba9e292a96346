"""Provides seed 003's three quadrupeds (section 2.1), generated from primitives: a 1 m cube
torso and capsule segments of radius 0.2 m, every joint within +-0.3 rad of its start, a touch
sensor on each lower leg.

- ``rhythm-radial-1dof``: a leg out of each side face, a flexion hinge at the hip and the knee;
  upper leg 1 m (horizontal), lower leg 1 m (vertical): 8 joints.
- ``rhythm-radial-2dof``: the upper leg split 0.2 m + 0.8 m, a transverse hinge (about the
  vertical) at the torso, then the flexion hinge, then the knee: 12 joints.
- ``rhythm-bilateral-2dof``: the same legs in two pairs along the body axis, out of the left and
  right faces near the front and the back, as a dog's.

Decisions where the seed is silent: every link weighs 1 kg (the seed's code family's default);
a segment's length is its joint-to-joint distance (the lower leg's: knee axis to sole), so the
hip stands at 1.0 m; servos give at most 40 N m (a hip holds ~7.5 N m standing) and run the
farm's servo law at the presets' gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

from evofarm.common.robot_info import RobotInfo

from .darwin_op import ACCEL_RANGE, GYRO_RANGE
from .primitives import box_link, capsule_link, hinge

RADIUS = 0.2
TORSO_M = 1.0
LINK_KG = 1.0
RANGE_RAD = 0.3
TORQUE_NM = 40.0
IMU = {f"accel_{a}": (-ACCEL_RANGE, ACCEL_RANGE) for a in "xyz"} | {f"gyro_{a}": (-GYRO_RANGE, GYRO_RANGE) for a in "xyz"}


@dataclass(frozen=True)
class Leg:
    name: str  # "N", "E", ... or "FL", "FR", ...
    at: tuple[float, float]  # where it leaves the torso (x, y), at the torso's centre height
    out: tuple[float, float]  # the unit direction it points in, on the ground plane


@dataclass
class Quadruped:
    """One of seed 003's body plans (see the module)."""

    name: str
    legs_of: tuple[Leg, ...]
    split: bool  # 2DOF: a 0.2 m transverse segment before the 0.8 m upper leg
    info: RobotInfo = field(init=False)

    def __post_init__(self) -> None:
        servos = []
        for leg in self.legs_of:
            servos += ([f"Turn{leg.name}"] if self.split else []) + [f"Hip{leg.name}", f"Knee{leg.name}"]
        self.servos = tuple(servos)
        self.touch = tuple((f"touch_{leg.name}", f"lower_{leg.name}") for leg in self.legs_of)
        sensors = dict(IMU) | {name: (0.0, 1.0) for name, _ in self.touch}  # 0/1, the network's -1/+1
        zero = {s: 0.0 for s in self.servos}
        self.info = RobotInfo(name=self.name, servos=self.servos, servo_range={s: (-RANGE_RAD, RANGE_RAD) for s in servos},
                              sensors=sensors, leg_poses={"stand": zero}, arm_poses={"none": {}}, base_pose=zero)

    knees = property(lambda self: tuple(s for s in self.servos if s.startswith("Knee")))
    legs = property(lambda self: self.servos)
    feet = property(lambda self: self.knees)  # the joints above the soles (levelled when placed)
    max_torque = property(lambda self: {s: TORQUE_NM for s in self.servos})
    accelerometer = (0.0, 0.0, 0.0)

    def urdf(self, fixed: Mapping[str, float]) -> str:
        parts = [f'<?xml version="1.0"?><robot name="{self.name}">', box_link("torso", (TORSO_M,) * 3, LINK_KG)]
        for leg in self.legs_of:
            ux, uy = leg.out
            yaw = math.atan2(uy, ux)
            flex = f"{-uy:.6g} {ux:.6g} 0"  # horizontal, across the leg: lifting it is a rotation about this
            along = f"0 {math.pi / 2:.6g} {yaw:.6g}"  # a capsule's z turned onto the leg's direction
            parent, at = "torso", f"{leg.at[0]:.6g} {leg.at[1]:.6g} 0"
            upper = 1.0
            if self.split:
                parts.append(capsule_link(f"turn_{leg.name}", RADIUS, 0.2, LINK_KG, f"{0.1 * ux:.6g} {0.1 * uy:.6g} 0", along))
                parts.append(hinge(f"Turn{leg.name}", parent, f"turn_{leg.name}", at, "0 0 1", RANGE_RAD, TORQUE_NM, fixed))
                parent, at, upper = f"turn_{leg.name}", f"{0.2 * ux:.6g} {0.2 * uy:.6g} 0", 0.8
            half = upper / 2
            parts.append(capsule_link(f"upper_{leg.name}", RADIUS, upper, LINK_KG, f"{half * ux:.6g} {half * uy:.6g} 0", along))
            parts.append(hinge(f"Hip{leg.name}", parent, f"upper_{leg.name}", at, flex, RANGE_RAD, TORQUE_NM, fixed))
            # The lower leg hangs from the knee: knee axis to sole 1 m (0.8 between cap centres + the cap).
            parts.append(capsule_link(f"lower_{leg.name}", RADIUS, 0.8, LINK_KG, "0 0 -0.4"))
            parts.append(hinge(f"Knee{leg.name}", f"upper_{leg.name}", f"lower_{leg.name}",
                               f"{upper * ux:.6g} {upper * uy:.6g} 0", flex, RANGE_RAD, TORQUE_NM, fixed))
        parts.append("</robot>")
        return "\n".join(parts)  # one element a line: PyBullet's parser fails on some one-line files of this size


H = TORSO_M / 2
RADIAL = (Leg("N", (H, 0.0), (1.0, 0.0)), Leg("W", (0.0, H), (0.0, 1.0)),
          Leg("S", (-H, 0.0), (-1.0, 0.0)), Leg("E", (0.0, -H), (0.0, -1.0)))
BILATERAL = (Leg("FL", (0.35, H), (0.0, 1.0)), Leg("FR", (0.35, -H), (0.0, -1.0)),
             Leg("BL", (-0.35, H), (0.0, 1.0)), Leg("BR", (-0.35, -H), (0.0, -1.0)))

MODELS = (Quadruped("rhythm-radial-1dof", RADIAL, split=False), Quadruped("rhythm-radial-2dof", RADIAL, split=True),
          Quadruped("rhythm-bilateral-2dof", BILATERAL, split=True))

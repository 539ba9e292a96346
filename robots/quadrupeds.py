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

RADIUS = 0.2
TORSO_M = 1.0
LINK_KG = 1.0
RANGE_RAD = 0.3
TORQUE_NM = 40.0
IMU = {f"accel_{a}": (-ACCEL_RANGE, ACCEL_RANGE) for a in "xyz"} | {f"gyro_{a}": (-GYRO_RANGE, GYRO_RANGE) for a in "xyz"}


def _inertial(mass: float, ixx: float, iyy: float, izz: float, xyz: str) -> str:
    return (f'<inertial><origin xyz="{xyz}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/></inertial>')


def _box_link(name: str, side: float, mass: float) -> str:
    i = mass * side * side / 6
    geometry = f'<geometry><box size="{side} {side} {side}"/></geometry>'
    return f'<link name="{name}">{_inertial(mass, i, i, i, "0 0 0")}<visual>{geometry}</visual><collision>{geometry}</collision></link>'


def _capsule_link(name: str, length: float, mass: float, xyz: str, rpy: str) -> str:
    """A capsule whose axis (its z) runs ``length`` between its cap centres, centred at ``xyz``
    and turned by ``rpy`` in its link's frame; inertia as a solid cylinder of that length."""
    r = RADIUS
    across = mass * (3 * r * r + length * length) / 12
    along = mass * r * r / 2
    # The inertia is in the capsule's frame; URDF's inertial origin carries the same rotation.
    geometry = f'<geometry><capsule radius="{r}" length="{length}"/></geometry>'
    origin = f'<origin xyz="{xyz}" rpy="{rpy}"/>'
    inertial = (f'<inertial>{origin}<mass value="{mass}"/><inertia ixx="{across:.6g}" iyy="{across:.6g}" '
                f'izz="{along:.6g}" ixy="0" ixz="0" iyz="0"/></inertial>')
    return f'<link name="{name}">{inertial}<visual>{origin}{geometry}</visual><collision>{origin}{geometry}</collision></link>'


def _joint(name: str, parent: str, child: str, xyz: str, axis: str, fixed: Mapping[str, float]) -> str:
    if name in fixed:  # rigid at its angle: the child turned about the axis
        ax = [float(a) for a in axis.split()]
        rpy = " ".join(str(fixed[name] * a) for a in ax)
        return (f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>'
                f'<origin xyz="{xyz}" rpy="{rpy}"/></joint>')
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>'
            f'<limit lower="{-RANGE_RAD}" upper="{RANGE_RAD}" effort="{TORQUE_NM}" velocity="10"/></joint>')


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
        parts = [f'<?xml version="1.0"?><robot name="{self.name}">', _box_link("torso", TORSO_M, LINK_KG)]
        for leg in self.legs_of:
            ux, uy = leg.out
            yaw = math.atan2(uy, ux)
            flex = f"{-uy:.6g} {ux:.6g} 0"  # horizontal, across the leg: lifting it is a rotation about this
            along = f"0 {math.pi / 2:.6g} {yaw:.6g}"  # a capsule's z turned onto the leg's direction
            parent, at = "torso", f"{leg.at[0]:.6g} {leg.at[1]:.6g} 0"
            upper = 1.0
            if self.split:
                parts.append(_capsule_link(f"turn_{leg.name}", 0.2, LINK_KG, f"{0.1 * ux:.6g} {0.1 * uy:.6g} 0", along))
                parts.append(_joint(f"Turn{leg.name}", parent, f"turn_{leg.name}", at, "0 0 1", fixed))
                parent, at, upper = f"turn_{leg.name}", f"{0.2 * ux:.6g} {0.2 * uy:.6g} 0", 0.8
            half = upper / 2
            parts.append(_capsule_link(f"upper_{leg.name}", upper, LINK_KG, f"{half * ux:.6g} {half * uy:.6g} 0", along))
            parts.append(_joint(f"Hip{leg.name}", parent, f"upper_{leg.name}", at, flex, fixed))
            # The lower leg hangs from the knee: knee axis to sole 1 m (0.8 between cap centres + the cap).
            parts.append(_capsule_link(f"lower_{leg.name}", 0.8 - 0.0, LINK_KG, "0 0 -0.4", "0 0 0"))
            parts.append(_joint(f"Knee{leg.name}", f"upper_{leg.name}", f"lower_{leg.name}",
                                f"{upper * ux:.6g} {upper * uy:.6g} 0", flex, fixed))
        parts.append("</robot>")
        return "".join(parts)


H = TORSO_M / 2
RADIAL = (Leg("N", (H, 0.0), (1.0, 0.0)), Leg("W", (0.0, H), (0.0, 1.0)),
          Leg("S", (-H, 0.0), (-1.0, 0.0)), Leg("E", (0.0, -H), (0.0, -1.0)))
BILATERAL = (Leg("FL", (0.35, H), (0.0, 1.0)), Leg("FR", (0.35, -H), (0.0, -1.0)),
             Leg("BL", (-0.35, H), (0.0, 1.0)), Leg("BR", (-0.35, -H), (0.0, -1.0)))

MODELS = (Quadruped("rhythm-radial-1dof", RADIAL, split=False), Quadruped("rhythm-radial-2dof", RADIAL, split=True),
          Quadruped("rhythm-bilateral-2dof", BILATERAL, split=True))

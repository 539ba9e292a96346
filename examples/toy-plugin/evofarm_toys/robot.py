"""A toy robot, plugged in through the registry alone (evofarm_toys.robot):
a 1 kg box on four legs, each a 0.12 m box on a hip-pitch servo, made as URDF text here."""

import math

from evofarm.common.robot_info import RobotInfo
from evofarm.robots import ROBOTS

HIPS = ("HipFL", "HipFR", "HipBL", "HipBR")
SENSORS = {f"accel_{a}": (-39.24, 39.24) for a in "xyz"} | {f"gyro_{a}": (-27.925, 27.925) for a in "xyz"}


def _box(name, size, mass, xyz="0 0 0"):
    x, y, z = size
    ixx, iyy, izz = (mass * (b * b + c * c) / 12 for b, c in ((y, z), (x, z), (x, y)))
    geometry = f'<geometry><box size="{x} {y} {z}"/></geometry>'
    return (f'<link name="{name}"><inertial><origin xyz="{xyz}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial>'
            f'<visual><origin xyz="{xyz}"/>{geometry}</visual><collision><origin xyz="{xyz}"/>{geometry}</collision></link>')


class ToyQuad:
    knees = ("HipFL", "HipFR")  # what F1-F5's knee reward reads
    legs = HIPS
    feet = HIPS  # their child links (the legs) stand on the ground
    max_torque = {h: 3.0 for h in HIPS}
    accelerometer = (0.0, 0.0, 0.0)
    info = RobotInfo(name="toy-quad", servos=HIPS, servo_range={h: (-0.8, 0.8) for h in HIPS}, sensors=SENSORS,
                     leg_poses={"stand": {h: 0.0 for h in HIPS}}, arm_poses={"none": {}},
                     base_pose={h: 0.0 for h in HIPS})

    def urdf(self, fixed):
        parts = ['<?xml version="1.0"?><robot name="toy-quad">', _box("torso", (0.3, 0.2, 0.05), 1.0)]
        for name, (x, y) in zip(HIPS, ((0.12, 0.08), (0.12, -0.08), (-0.12, 0.08), (-0.12, -0.08))):
            leg = f"leg_{name}"
            parts.append(_box(leg, (0.03, 0.03, 0.12), 0.1, "0 0 -0.06"))
            kind = "fixed" if name in fixed else "revolute"
            parts.append(f'<joint name="{name}" type="{kind}"><parent link="torso"/><child link="{leg}"/>'
                         f'<origin xyz="{x} {y} -0.025" rpy="0 {fixed.get(name, 0.0)} 0"/><axis xyz="0 1 0"/>'
                         f'<limit lower="-0.8" upper="0.8" effort="3" velocity="{2 * math.pi}"/></joint>')
        parts.append("</robot>")
        return "".join(parts)


ROBOTS["toy-quad"] = ToyQuad()

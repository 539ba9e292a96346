"""Provides the PyBullet world of one robot: loaded once, reset by restoreState.

Headless (DIRECT) unless a GUI is asked for (replays). The world holds the robot on a plane,
standing in an experiment's initial pose, saved once per pose and restored for every
evaluation. Sub-steps are separate ``stepSimulation`` calls (so motor force caps mean what they
say, see pybullet-notes.md).

Servos are the seed's simulator's (Webots' motors): a P controller whose target
velocity is ``servo_gain`` times the error, within the speed limit, changing by at most
``servo_acceleration`` per second, driven with at most the MX-28's torque, on joints with
``joint_damping``. The velocity law runs every sub-step, as Webots runs it every basic step.
Without an acceleration limit the same law is PyBullet's own position motor (one command a frame).
With ``servo_update = "frame"`` the law runs once a frame and its velocity holds for the frame's
sub-steps (the RoboCup 3D simulator's hinges take a velocity each 20 ms cycle).
(Webots' static friction of 0.025 N m, 1 % of the servo's torque, has no place here: a PyBullet
joint has one motor, and the servo is it.)

Readings per frame: every servo angle, the torso link frame's origin (the robot's position:
the midpoint between the shoulder-pitch axes, not the torso's centre of mass), and the IMU: a
torso accelerometer (specific force in the torso frame, gravity included, m/s^2) and gyroscope
(rad/s in the torso frame).
"""

from __future__ import annotations

import math
import os
import tempfile
from itertools import chain

import numpy as np


def _import_pybullet_quietly():
    """PyBullet prints a build banner on stderr at import; keep stderr for our own one-line messages."""
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


p = _import_pybullet_quietly()

from evofarm.common.experiment import SimulationSection
from evofarm.common.robot_info import RobotModel

GRAVITY = 9.81
SETTLE_S = 2.0  # simulated seconds a placed robot stands before its state is saved
IMU = ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")  # the robot's sensor names


class SimulationError(RuntimeError):
    """The simulation produced non-finite numbers or failed."""


class RobotWorld:
    """A PyBullet client with a plane and a robot.

    Args:
        settings: the experiment's simulation section (step, sub-steps, solver, friction).
        model: the robot.
        gui: open the PyBullet window instead of running headless.
        fixed: servos rigid at these angles (``simulation.hold = "fixed"``).
    """

    def __init__(self, settings: SimulationSection, model: RobotModel, gui: bool = False,
                 fixed: dict[str, float] | None = None):
        self.settings, self.model = settings, model
        self.cid = p.connect(p.GUI if gui else p.DIRECT)
        if self.cid < 0:
            raise SimulationError("PyBullet could not start a physics client")
        self.dt = settings.frame_s / settings.substeps
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.dt,
            numSubSteps=0,
            numSolverIterations=settings.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=self.cid,
        )
        plane_shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=self.cid)
        self.plane = p.createMultiBody(0, plane_shape, physicsClientId=self.cid)
        p.changeDynamics(self.plane, -1, lateralFriction=settings.friction, physicsClientId=self.cid)
        self.robot = self._load(fixed or {})
        info = model.info
        n_links = p.getNumJoints(self.robot, physicsClientId=self.cid)
        self.link_of = {p.getJointInfo(self.robot, j, physicsClientId=self.cid)[1].decode(): j for j in range(n_links)}
        self.servos = info.servos  # readings always cover every servo, in model order
        self._index = {n: i for i, n in enumerate(self.servos)}
        self.fixed = dict(fixed or {})
        # Servos that are joints in this model (the others are rigid at their pose).
        self.movable = np.array([i for i, n in enumerate(self.servos) if n not in self.fixed], dtype=np.intp)
        self.joints = [self.link_of[self.servos[i]] for i in self.movable]
        n_servo = len(self.servos)
        # What `sense` reads, in order: the joints' angles (rad), then the accelerometer (m/s^2)
        # and the gyroscope (rad/s), torso frame.
        # Contact sensors: touch (1 while the link touches the ground, else 0) and force (the
        # ground's normal force on the link, N).
        touch, force = tuple(getattr(model, "touch", ())), tuple(getattr(model, "force", ()))
        self.touch_names = tuple(name for name, _ in touch)
        self.force_names = tuple(name for name, _ in force)
        link_index = {p.getJointInfo(self.robot, j, physicsClientId=self.cid)[12].decode(): j for j in range(n_links)}
        self._touch_links = [link_index[link] for _, link in touch]
        self._force_links = [link_index[link] for _, link in force]
        # Contacts a fitness or a trace reads on a robot without touch sensors (`contacts`).
        self.contact_names = tuple(name for name, _ in getattr(model, "contacts", ()))
        self._contact_links = [link_index[link] for _, link in getattr(model, "contacts", ())]
        self.sensed = (*(self.servos[i] for i in self.movable), *IMU, *self.touch_names, *self.force_names)
        # An observation row: every servo angle (rad, model order; rigid ones at their angle), the IMU, the contact sensors.
        extra = len(IMU) + len(touch) + len(force)
        self._rest_row = np.array([self.fixed.get(n, 0.0) for n in self.servos] + [0.0] * extra)
        self._sensed = np.concatenate([self.movable, np.arange(n_servo, n_servo + extra)]).astype(np.intp)
        self.knees = np.array([self._index[n] for n in model.knees], dtype=np.intp)
        self.max_torque = [model.max_torque[self.servos[i]] for i in self.movable]
        # POSITION_CONTROL asks for joint speed = positionGain * error / step (pybullet-notes.md).
        self.gains = [settings.servo_gain * self.dt] * len(self.joints)
        self._per_frame_law = settings.servo_update == "frame"  # the velocity law once a frame, held
        self._ramped = settings.servo_acceleration > 0.0 and not self._per_frame_law  # in Python, every sub-step
        self._dv = settings.servo_acceleration * (settings.frame_s if self._per_frame_law else self.dt)
        self._targets: list[float] = []
        self._v = [0.0] * len(self.joints)  # the servos' commanded velocities
        # Drag off (it is not the robot's), links' friction 1 so the contact's is the plane's.
        p.changeDynamics(self.robot, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=self.cid)
        # Friction anchors stop the soles creeping under a standing robot (without them a still
        # robot rocked on its soles for the whole evaluation).
        for link in range(-1, n_links):
            p.changeDynamics(self.robot, link, lateralFriction=1.0, frictionAnchor=1, physicsClientId=self.cid)
        for j, force in zip(self.joints, self.max_torque):
            p.changeDynamics(self.robot, j, jointDamping=settings.joint_damping, physicsClientId=self.cid)
            # maxVelocity survives later array commands and restores (pybullet-notes.md).
            if not (self._ramped or self._per_frame_law):
                p.setJointMotorControl2(
                    self.robot, j, p.POSITION_CONTROL, targetPosition=0.0, force=force,
                    maxVelocity=settings.servo_max_velocity, physicsClientId=self.cid,
                )
        # Link frame = base frame * inverse(local inertial frame).
        ip, io = p.getDynamicsInfo(self.robot, -1, physicsClientId=self.cid)[3:5]
        inv_pos, inv_orn = p.invertTransform(ip, io)
        self._inertial_rot = None if np.allclose(io, (0, 0, 0, 1)) else tuple(p.getMatrixFromQuaternion(inv_orn))
        self._inertial_pos = tuple(ip)
        acc = model.accelerometer
        self._acc_from_com = tuple(a - b for a, b in zip(acc, ip))  # accelerometer - COM, link frame
        self._states: dict[tuple[tuple[str, float], ...], int] = {}
        self._gravity = (0.0, 0.0, -GRAVITY)
        self._v_prev = (0.0, 0.0, 0.0)
        self._per_frame = 1.0 / settings.frame_s

    def _load(self, fixed: dict[str, float]) -> int:
        """Loads the robot's URDF (with rigid joints for the servos in ``fixed``)."""
        fd, path = tempfile.mkstemp(suffix=".urdf", prefix="evofarm-")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(self.model.urdf(fixed))
            return p.loadURDF(path, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self.cid)
        finally:
            os.remove(path)

    def close(self) -> None:
        if self.cid >= 0:
            p.disconnect(physicsClientId=self.cid)
            self.cid = -1

    def __enter__(self) -> RobotWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- setting up ------------------------------------------------------------------------

    def observations(self, readings: list) -> np.ndarray:
        """Observation rows (every servo angle in model order, rigid ones at their angle, then
        the IMU) of `sense`'s readings, one row per frame."""
        rows = np.tile(self._rest_row, (len(readings), 1))
        rows[:, self._sensed] = as_array(readings, len(self.sensed))
        return rows

    def start(self, pose: dict[str, float], slope_deg: float = 0.0) -> None:
        """Puts the robot at rest in ``pose`` with its soles on the ground (`sense` then reads
        frame 0 with ``first=True``).

        The first time a pose is asked for, the robot is placed and the world saved; later
        calls restore that state (bodies, velocities, contacts). Gravity and motor commands
        are not part of a saved state, so they are set here every time.
        """
        key = tuple(sorted(pose.items()))
        state = self._states.get(key)
        if state is None:
            self._place(pose)
            self._states[key] = state = p.saveState(physicsClientId=self.cid)
        p.restoreState(stateId=state, physicsClientId=self.cid)
        # A slope of theta about y (+theta makes +x downhill) is gravity tilted in the plane's frame.
        th = math.radians(slope_deg)
        self._gravity = (GRAVITY * math.sin(th), 0.0, -GRAVITY * math.cos(th))
        p.setGravity(*self._gravity, physicsClientId=self.cid)
        self._v = [0.0] * len(self.joints)  # a restored robot is at rest, its servos too
        self.command([pose[n] for n in self.servos])

    def _place(self, pose: dict[str, float]) -> None:
        cid, r = self.cid, self.robot
        self._v = [0.0] * len(self.joints)
        for j, i in zip(self.joints, self.movable):
            p.resetJointState(r, j, pose[self.servos[i]], 0.0, physicsClientId=cid)
        p.resetBasePositionAndOrientation(r, [0, 0, 1.0], [0, 0, 0, 1], physicsClientId=cid)
        # Pitch the torso so that the soles are level (the walk-ready pose leans it forward). Only
        # the feet's mean pitch: their small rolls are mirrored, so levelling one would tilt the other.
        pitch = np.mean([
            p.getEulerFromQuaternion(
                p.getLinkState(r, self.link_of[f], computeForwardKinematics=True, physicsClientId=cid)[5]
            )[1]
            for f in self.model.feet
        ])
        level = p.getQuaternionFromEuler([0.0, -pitch, 0.0])
        p.resetBasePositionAndOrientation(r, [0, 0, 1.0], level, physicsClientId=cid)
        gap = min(c[8] for c in p.getClosestPoints(r, self.plane, 2.0, physicsClientId=cid))
        p.resetBasePositionAndOrientation(r, [0, 0, 1.0 - gap], level, physicsClientId=cid)
        p.resetBaseVelocity(r, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        # Let it settle under gravity with the servos holding the pose, then start from there:
        # a robot at rest, its servos loaded, its soles in contact.
        held = [pose[n] for n in self.servos]
        self.command(held)
        p.setGravity(0, 0, -GRAVITY, physicsClientId=cid)
        for _ in range(int(round(SETTLE_S / self.settings.frame_s))):
            if self._per_frame_law:
                self.command(held)  # its velocity holds for a frame only
            self.step_frame()
        # Put the settled robot's position (the torso link frame's origin) at x = y = 0.
        origin, _ = self.sense(first=True)
        com, orn = p.getBasePositionAndOrientation(r, physicsClientId=cid)
        p.resetBasePositionAndOrientation(r, [com[0] - origin[0], com[1] - origin[1], com[2]], orn, physicsClientId=cid)

    # ---- running ---------------------------------------------------------------------------

    def command(self, targets) -> None:
        """Position targets (rad) for every servo, in model order (rigid ones are ignored)."""
        self.drive(np.asarray(targets)[self.movable])

    def drive(self, targets) -> None:
        """Position targets (rad), one per joint of `movable`, in that order (the per-frame call)."""
        if self._ramped:
            self._targets = list(targets)
            return
        if self._per_frame_law:
            self._targets = list(targets)
            self._servo_step()
            return
        p.setJointMotorControlArray(
            self.robot, self.joints, p.POSITION_CONTROL, targetPositions=targets,
            forces=self.max_torque, positionGains=self.gains, physicsClientId=self.cid,
        )

    def step_frame(self, push: tuple[float, float, float] | None = None) -> None:
        """Advances one frame; ``push`` is a force (N, world frame) on the torso's centre of mass."""
        cid, r = self.cid, self.robot
        for _ in range(self.settings.substeps):
            if self._ramped:
                self._servo_step()
            if push is not None:
                com, _ = p.getBasePositionAndOrientation(r, physicsClientId=cid)
                p.applyExternalForce(r, -1, push, com, p.WORLD_FRAME, physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)

    def _servo_step(self) -> None:
        """Webots' position control for one step (or a frame): v = gain * error, within the speed
        limit, at most ``dv`` from the last commanded v (if ``dv`` > 0), then a velocity motor with
        the servo's torque."""
        cid, r, s = self.cid, self.robot, self.settings
        gain, top, dv = s.servo_gain, s.servo_max_velocity, self._dv
        v = []
        for target, state, last in zip(self._targets, p.getJointStates(r, self.joints, physicsClientId=cid), self._v):
            u = gain * (target - state[0])
            u = top if u > top else -top if u < -top else u
            if dv > 0.0:  # no acceleration limit: dv 0
                hi, lo = last + dv, last - dv
                u = hi if u > hi else lo if u < lo else u
            v.append(u)
        self._v = v
        p.setJointMotorControlArray(r, self.joints, p.VELOCITY_CONTROL, targetVelocities=v, forces=self.max_torque,
                                    physicsClientId=cid)

    def sense(self, first: bool = False) -> tuple[tuple[float, float, float], list[float]]:
        """Reads the robot after the last frame: its position, and the readings named by
        `sensed` (``first``: the robot is at rest, the accelerometer reads gravity alone).

        Plain floats and lists: per frame they are cheaper than numpy's call overhead (this runs
        640 times per evaluation, next to the physics); `observations` makes arrays of them.
        """
        cid, r = self.cid, self.robot
        values = [s[0] for s in p.getJointStates(r, self.joints, physicsClientId=cid)]  # MultiDof: ~1.7x the cost
        (cx, cy, cz), orn = p.getBasePositionAndOrientation(r, physicsClientId=cid)
        (lx, ly, lz), (wx, wy, wz) = p.getBaseVelocity(r, physicsClientId=cid)
        m = p.getMatrixFromQuaternion(orn)
        if self._inertial_rot is not None:
            m = _matmul(m, self._inertial_rot)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = m  # torso link frame, row-major
        px, py, pz = self._inertial_pos
        origin = (cx - (r00 * px + r01 * py + r02 * pz), cy - (r10 * px + r11 * py + r12 * pz),
                  cz - (r20 * px + r21 * py + r22 * pz))
        # Velocity of the accelerometer's point, v_com + w x d, differenced over one frame.
        qx, qy, qz = self._acc_from_com
        dx, dy, dz = r00 * qx + r01 * qy + r02 * qz, r10 * qx + r11 * qy + r12 * qz, r20 * qx + r21 * qy + r22 * qz
        v = (lx + wy * dz - wz * dy, ly + wz * dx - wx * dz, lz + wx * dy - wy * dx)
        gx, gy, gz = self._gravity
        if first:
            ax, ay, az = -gx, -gy, -gz
        else:
            k = self._per_frame
            vp = self._v_prev
            ax, ay, az = (v[0] - vp[0]) * k - gx, (v[1] - vp[1]) * k - gy, (v[2] - vp[2]) * k - gz
        self._v_prev = v
        values += (r00 * ax + r10 * ay + r20 * az, r01 * ax + r11 * ay + r21 * az, r02 * ax + r12 * ay + r22 * az,
                   r00 * wx + r10 * wy + r20 * wz, r01 * wx + r11 * wy + r21 * wz, r02 * wx + r12 * wy + r22 * wz)
        if self._touch_links or self._force_links:  # one query for all of the robot's contacts with the ground
            contacts = p.getContactPoints(r, self.plane, physicsClientId=cid)
            down = {c[3] for c in contacts}
            values += [1.0 if link in down else 0.0 for link in self._touch_links]
            for link in self._force_links:
                values.append(sum(c[9] for c in contacts if c[3] == link))
        return origin, values


    def contacts(self) -> list[float]:
        """Whether each of the model's `contact_names` links touches the ground now (1.0 or 0.0):
        not a reading (the robot has no such sensor), what a fitness and a trace see."""
        down = {c[3] for c in p.getContactPoints(self.robot, self.plane, physicsClientId=self.cid)}
        return [1.0 if link in down else 0.0 for link in self._contact_links]


def as_array(rows: list, width: int) -> np.ndarray:
    """A (len(rows), width) array of a list of equal-length float sequences (2-3x np.array's speed)."""
    return np.fromiter(chain.from_iterable(rows), np.float64, len(rows) * width).reshape(len(rows), width)


def _matmul(a, b):
    """Product of two row-major 3x3 matrices given as 9-tuples (b is the inertial frame's inverse)."""
    return tuple(sum(a[3 * i + k] * b[3 * k + j] for k in range(3)) for i in range(3) for j in range(3))

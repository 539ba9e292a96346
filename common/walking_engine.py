"""Provides the DARwIn-OP's own walking gait: the ROBOTIS walking engine and the leg's inverse kinematics.

The engine that ships with the robot (and with Webots' DARwIn-OP, which seed 002 used) is open
loop: every 8 ms tick it places both feet relative to the hips with sines of the gait phase and
turns each foot pose into six leg angles. One period holds two single-support phases (left foot
swinging, then right), each ``(1 - dsp_ratio) / 2`` of the period, centred on a quarter and three
quarters of the period, with double support around them:

- **swap** (the body's sway, both feet alike): sideways ``y_swap`` over the period, vertical
  ``z_swap`` over half a period, fore-aft ``x_move * step_fb_ratio`` over half a period;
- **move** (the swinging foot): forward ``x_move`` (sideways ``y_move``, turning ``a_move``) over
  its single-support phase, half a sine that holds its end value outside it; the foot rises by
  ``z_move`` (foot height) and comes down within the same phase;
- the hip roll of the stance leg adds ``pelvis_offset`` (the swing leg 0.35 of it), the hip pitch
  ``hip_pitch_offset`` leans the torso forward, the shoulders swing ``x_move * arm_swing_gain``
  degrees against the legs;
- step amplitudes take effect at the middle of a single-support phase, so a gait starts by
  stepping in place for half a period; at the middle of the period the clock is set to exactly
  half the period (the engine's own rule; with 600 ms and 8 ms ticks the second half runs 4 ms
  late);
- with ``balance`` on, the gyroscope's roll and pitch rates feed the hip roll, knee, ankle pitch
  and ankle roll (the engine's gains, in its units: MX-28 steps per count of Webots' gyroscope).

The engine drives a `Body`: the DARwIn-OP's legs (the default) or another robot's of the same
kind (hip yaw, roll and pitch about one point, knee, ankle pitch and roll about one point), such
as seed 000's NAO.

Lengths are in millimetres and angles in degrees, as the engine's parameters are published;
`WalkingEngine.tick` returns servo angles in radians in this project's convention (the Webots and
ROBOTIS framework angles). Pure Python: no simulator, no numpy on the per-tick path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Mapping

TICK_MS = 8.0  # the DARwIn-OP engine's time unit
# One MX-28 step is 360/4096 degrees; Webots' gyroscope reads 512 counts per 27.925 rad/s.
DEG_PER_STEP = 360.0 / 4096.0
GYRO_COUNTS_PER_RAD_S = 512.0 / 27.925


@dataclass(frozen=True)
class Body:
    """A robot as the engine drives it: the leg's lengths (hip to knee, knee to ankle, ankle to
    sole, in mm), the 14 servos in the engine's order (right leg: hip yaw, hip roll, hip pitch,
    knee, ankle pitch, ankle roll; left leg; right and left shoulder pitch), each servo's sign
    against the engine's angle and its rest angle (deg), and the engine's tick."""

    thigh_mm: float
    calf_mm: float
    ankle_mm: float
    joints: tuple[str, ...]
    sign: tuple[int, ...]
    rest_deg: tuple[float, ...]
    tick_ms: float = TICK_MS

    @property
    def leg_mm(self) -> float:
        return self.thigh_mm + self.calf_mm + self.ankle_mm

    @property
    def rest(self) -> tuple[float, ...]:
        return tuple(math.radians(a) for a in self.rest_deg)


# The DARwIn-OP (ROBOTIS Kinematics: LEG_SIDE_OFFSET 37, THIGH 93, CALF 93, ANKLE 33.5 mm; every
# angle at rest 0 but the shoulders').
DARWIN = Body(93.0, 93.0, 33.5,
              ("PelvYR", "PelvR", "LegUpperR", "LegLowerR", "AnkleR", "FootR",
               "PelvYL", "PelvL", "LegUpperL", "LegLowerL", "AnkleL", "FootL", "ShoulderR", "ShoulderL"),
              (-1, -1, 1, 1, -1, 1, -1, -1, -1, -1, 1, 1, 1, -1), (0.0,) * 12 + (-48.345, 41.313))
# Seed 000's NAO (robots/nao.py): knee 100 mm below the hip, ankle 120 mm below the knee, sole 50 mm
# below the ankle; its hinges turn as the engine's angles do (hip and ankle rolls about x, the
# pitches about y, the knee positive bent), so every sign is +1. The engine's hip yaw drives the
# hip yaw-pitch hinge, whose axis is tilted: a gait that needs a hip yaw (turning, yawed or
# pitched feet: a_move, yaw_offset, pitch_offset) is not what it asks for on this robot. One tick
# per 20 ms control cycle.
NAO = Body(100.0, 120.0, 50.0,
           tuple(f"{side}{j}" for side in "RL" for j in ("HipYawPitch", "HipRoll", "HipPitch", "KneePitch",
                                                        "AnklePitch", "AnkleRoll")) + ("RShoulderPitch", "LShoulderPitch"),
           (1,) * 14, (0.0,) * 14, tick_ms=20.0)
BODIES = {"darwin-op": DARWIN, "nao": NAO}

# The DARwIn-OP's figures under their old names.
THIGH_MM, CALF_MM, ANKLE_MM, LEG_MM = DARWIN.thigh_mm, DARWIN.calf_mm, DARWIN.ankle_mm, DARWIN.leg_mm
JOINTS = DARWIN.joints
_HIP_ROLL = (1, 7)
_HIP_PITCH = (2, 8)


@dataclass(frozen=True)
class GaitParameters:
    """The engine's parameters; the defaults are the DARwIn-OP's (its ``config.ini``) walking
    forward with 20 mm steps."""

    period_ms: float = 600.0
    dsp_ratio: float = 0.1
    step_fb_ratio: float = 0.28
    x_offset: float = -10.0
    y_offset: float = 5.0
    z_offset: float = 20.0
    roll_offset: float = 0.0
    pitch_offset: float = 0.0
    yaw_offset: float = 0.0
    hip_pitch_offset: float = 13.0
    x_move: float = 20.0
    y_move: float = 0.0
    a_move: float = 0.0
    z_move: float = 40.0
    y_swap: float = 20.0
    z_swap: float = 5.0
    pelvis_offset: float = 3.0
    arm_swing_gain: float = 1.5
    balance: bool = False
    balance_knee_gain: float = 0.3
    balance_ankle_pitch_gain: float = 0.9
    balance_hip_roll_gain: float = 0.5
    balance_ankle_roll_gain: float = 1.0

    def with_values(self, values: Mapping[str, float]) -> GaitParameters:
        return replace(self, **values)


# What each parameter means, its unit and the range a genome may give it (`gait.evolve`).
PARAMETERS: dict[str, tuple[str, tuple[float, float]]] = {
    "period_ms": ("gait period (ms)", (300.0, 1200.0)),
    "dsp_ratio": ("share of the period in double support", (0.0, 0.5)),
    "step_fb_ratio": ("fore-aft body sway per mm of step", (0.0, 1.0)),
    "x_offset": ("feet forward of the hips (mm)", (-40.0, 40.0)),
    "y_offset": ("feet wider than the hips, both together (mm)", (-20.0, 40.0)),
    "z_offset": ("crouch: hips lowered by (mm)", (0.0, 60.0)),
    "roll_offset": ("feet rolled outward, both together (deg)", (-10.0, 10.0)),
    "pitch_offset": ("feet pitched (deg)", (-15.0, 15.0)),
    "yaw_offset": ("feet yawed outward, both together (deg)", (-15.0, 15.0)),
    "hip_pitch_offset": ("torso lean forward (deg)", (-10.0, 30.0)),
    "x_move": ("step length forward (mm)", (-40.0, 60.0)),
    "y_move": ("step sideways (mm)", (-40.0, 40.0)),
    "a_move": ("turn per step (deg)", (-30.0, 30.0)),
    "z_move": ("foot height (mm)", (0.0, 80.0)),
    "y_swap": ("sideways body sway (mm)", (0.0, 60.0)),
    "z_swap": ("vertical body sway (mm)", (0.0, 20.0)),
    "pelvis_offset": ("hip roll of the stance leg (deg)", (-10.0, 15.0)),
    "arm_swing_gain": ("shoulder swing, degrees per mm of step", (0.0, 4.0)),
    "balance": ("gyroscope feedback on (true/false)", (0.0, 1.0)),
    "balance_knee_gain": ("knee steps per gyroscope count (pitch)", (0.0, 4.0)),
    "balance_ankle_pitch_gain": ("ankle pitch steps per gyroscope count (pitch)", (0.0, 4.0)),
    "balance_hip_roll_gain": ("hip roll steps per gyroscope count (roll)", (0.0, 4.0)),
    "balance_ankle_roll_gain": ("ankle roll steps per gyroscope count (roll)", (0.0, 4.0)),
}
EVOLVABLE = tuple(n for n in PARAMETERS if n != "balance")
assert tuple(f.name for f in fields(GaitParameters)) == tuple(PARAMETERS)


def _wave(t: float, period: float, shift: float, amplitude: float, offset: float) -> float:
    """The engine's one waveform: ``amplitude * sin(2 pi t / period - shift) + offset``."""
    return amplitude * math.sin(2.0 * math.pi / period * t - shift) + offset


def _clamp(t: float, lo: float, hi: float) -> float:
    return lo if t < lo else hi if t > hi else t


class WalkingEngine:
    """The engine's state between ticks: its clock and the step amplitudes in force.

    Args:
        params: the gait.
        body: the robot it drives.
    """

    def __init__(self, params: GaitParameters, body: Body = DARWIN):
        self.p = params
        self.body = body
        if params.period_ms <= 0.0 or not 0.0 <= params.dsp_ratio < 1.0:
            raise ValueError(f"no gait with period {params.period_ms} ms and double support {params.dsp_ratio}")
        self.time_ms = 0.0
        self._set_timing()
        self._set_moves(0.0, 0.0, 0.0)  # a gait starts in place; its steps come in at the first phase
        self._cache: dict[tuple[float, float, float, float], tuple[float, ...]] = {}
        self._last = self._angles(0.0) or body.rest  # what a tick gives while its feet are out of reach

    def _set_timing(self) -> None:
        p = self.p
        period, ssp = p.period_ms, 1.0 - p.dsp_ratio
        self.period = period
        self.ssp_ms = period * ssp  # each foot's swing is half of it
        self.l_start, self.l_end = (1.0 - ssp) * period / 4, (1.0 + ssp) * period / 4
        self.r_start, self.r_end = (3.0 - ssp) * period / 4, (3.0 + ssp) * period / 4
        self.phase1 = (self.l_start + self.l_end) / 2
        self.phase2 = (self.l_end + self.r_start) / 2
        self.phase3 = (self.r_start + self.r_end) / 2

    def _set_moves(self, x: float, y: float, a: float) -> None:
        """The step amplitudes (mm, mm, deg) in force until the next mid-phase."""
        self.x_amp = x
        self.y_amp = y / 2
        self.y_shift = abs(self.y_amp)
        self.a_amp = math.radians(a) / 2
        self.a_shift = abs(self.a_amp)

    def tick(self, gyro_roll: float = 0.0, gyro_pitch: float = 0.0) -> tuple[float, ...]:
        """One tick: the servo angles (rad) of the body's joints at the engine's clock, which then
        advances. ``gyro_roll`` and ``gyro_pitch`` (rad/s about the torso's x and y axes) are used
        with ``balance`` on."""
        p, t = self.p, self.time_ms
        tick = self.body.tick_ms
        half = tick / 2
        if t == 0.0:
            self._set_timing()
        elif self.phase1 - half <= t < self.phase1 + half or self.phase3 - half <= t < self.phase3 + half:
            self._set_moves(p.x_move, p.y_move, p.a_move)
        elif self.phase2 - half <= t < self.phase2 + half:
            self._set_timing()
            t = self.time_ms = self.phase2
        key = (t, self.x_amp, self.y_amp, self.a_amp)
        angles = self._cache.get(key)
        if angles is None:
            angles = self._cache[key] = self._angles(t) or self._last  # out of reach: the engine keeps its last
        self._last = angles
        self.time_ms = t + tick
        if self.time_ms >= self.period:
            self.time_ms = 0.0
        if not p.balance:
            return angles
        return self._balanced(angles, gyro_roll, gyro_pitch)

    def _angles(self, t: float) -> tuple[float, ...] | None:
        """The servo angles (rad) at time ``t`` of the period with the amplitudes in force; None
        when a foot is out of the leg's reach."""
        p = self.p
        period, x_amp = self.period, self.x_amp
        x_swap = _wave(t, period / 2, math.pi, x_amp * p.step_fb_ratio, 0.0)
        y_swap = _wave(t, period, 0.0, p.y_swap + self.y_shift * 0.04, 0.0)
        z_swap = _wave(t, period / 2, 1.5 * math.pi, p.z_swap, p.z_swap)

        # The swinging foot's forward, sideways and turning moves: half a sine over its swing,
        # held at its ends; the left foot's in the first half of the period, the right's (the
        # same, half a cycle on) in the second. Both feet move, in opposite directions.
        move_period = self.ssp_ms
        if t <= self.r_start:
            tm, start, flip = _clamp(t, self.l_start, self.l_end), self.l_start, 0.0
        else:
            tm, start, flip = _clamp(t, self.r_start, self.r_end), self.r_start, math.pi
        shift = math.pi / 2 + 2.0 * math.pi / move_period * start + flip
        x_l = _wave(tm, move_period, shift, x_amp, 0.0)
        y_l = _wave(tm, move_period, shift, self.y_amp, self.y_shift)
        c_l = _wave(tm, move_period, shift, self.a_amp, self.a_shift)
        x_r, y_r, c_r = -x_l, -y_l, -c_l

        # Each foot rises and comes down within its own swing.
        z_period = self.ssp_ms / 2
        z_amp = p.z_move / 2

        def lift(start: float, end: float) -> float:
            return _wave(_clamp(t, start, end), z_period, math.pi / 2 + 2.0 * math.pi / z_period * start,
                         z_amp, z_amp / 2)

        z_l, z_r = lift(self.l_start, self.l_end), lift(self.r_start, self.r_end)

        # The stance leg's hip roll carries the pelvis offset, the swing leg's a third of it.
        swing = p.pelvis_offset * 0.35
        pelvis_l = pelvis_r = 0.0
        if self.l_start < t <= self.l_end:
            s = math.pi / 2 + 2.0 * math.pi / z_period * self.l_start
            pelvis_l = _wave(t, z_period, s, swing / 2, swing / 2)
            pelvis_r = _wave(t, z_period, s, -p.pelvis_offset / 2, -p.pelvis_offset / 2)
        elif self.r_start < t <= self.r_end:
            s = math.pi / 2 + 2.0 * math.pi / z_period * self.r_start
            pelvis_l = _wave(t, z_period, s, p.pelvis_offset / 2, p.pelvis_offset / 2)
            pelvis_r = _wave(t, z_period, s, -swing / 2, -swing / 2)

        roll, pitch, yaw = math.radians(p.roll_offset), math.radians(p.pitch_offset), math.radians(p.yaw_offset)
        body = self.body
        right = leg_angles(x_swap + x_r + p.x_offset, y_swap + y_r - p.y_offset / 2, z_swap + z_r + p.z_offset,
                           -roll / 2, pitch, c_r - yaw / 2, body)
        left = leg_angles(x_swap + x_l + p.x_offset, y_swap + y_l + p.y_offset / 2, z_swap + z_l + p.z_offset,
                          roll / 2, pitch, c_l + yaw / 2, body)
        if right is None or left is None:
            return None
        if x_amp == 0.0:
            arm_r = arm_l = 0.0
        else:
            arm_r = _wave(t, period, 1.5 * math.pi, -x_amp * p.arm_swing_gain, 0.0)
            arm_l = -arm_r
        engine = [math.degrees(a) for a in (*right, *left)] + [arm_r, arm_l]
        out = []
        sign = body.sign
        for i, a in enumerate(engine):
            deg = body.rest_deg[i] + sign[i] * a
            if i in _HIP_ROLL:
                deg += sign[i] * (pelvis_r if i == 1 else pelvis_l)
            elif i in _HIP_PITCH:
                deg -= sign[i] * p.hip_pitch_offset
            out.append(math.radians(deg))
        return tuple(out)

    def _balanced(self, angles: tuple[float, ...], gyro_roll: float, gyro_pitch: float) -> tuple[float, ...]:
        """The gyroscope feedback of the engine: Webots' gyroscope counts (x: -roll rate, y:
        -pitch rate, 512 per 27.925 rad/s) times the gains, in MX-28 steps."""
        p = self.p
        rl = -gyro_roll * GYRO_COUNTS_PER_RAD_S * DEG_PER_STEP  # degrees per step, times counts
        fb = -gyro_pitch * GYRO_COUNTS_PER_RAD_S * DEG_PER_STEP
        out = list(angles)
        for leg in (0, 6):
            for j, err, gain, sign in ((1, rl, p.balance_hip_roll_gain, 1.0), (3, fb, p.balance_knee_gain, -1.0),
                                       (4, fb, p.balance_ankle_pitch_gain, -1.0),
                                       (5, rl, p.balance_ankle_roll_gain, -1.0)):
                i = leg + j
                out[i] += math.radians(sign * self.body.sign[i] * err * gain)
        return tuple(out)


def leg_angles(x: float, y: float, z: float, roll: float, pitch: float, yaw: float,
               body: Body = DARWIN) -> tuple[float, ...] | None:
    """The leg's six angles (rad: hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll, in
    the engine's convention) that put the sole at (x, y, z) mm and (roll, pitch, yaw) rad, ``z``
    measured up from the sole's position with the leg straight; None when it is out of reach.

    The closed form of a leg like the DARwIn-OP's (hip yaw, then hip roll and pitch about one point, knee,
    ankle pitch and roll about one point): the knee from the hip-ankle distance, the ankle roll
    from the hip seen in the foot's frame, hip yaw and roll from the orientation left after the
    ankle roll, and the pitches from the sagittal triangle.
    """
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    # The foot's orientation R = Rz(yaw) Ry(pitch) Rx(roll), row by row; the sole relative to the hip.
    r00, r01, r02 = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    r10, r11, r12 = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    r20, r21, r22 = -sp, cp * sr, cp * cr
    thigh, calf, ankle = body.thigh_mm, body.calf_mm, body.ankle_mm
    px, py, pz = x, y, z - body.leg_mm
    # The ankle's centre: up the foot's own z axis from the sole.
    ax, ay, az = px + r02 * ankle, py + r12 * ankle, pz + r22 * ankle
    reach = (ax * ax + ay * ay + az * az - thigh ** 2 - calf ** 2) / (2.0 * thigh * calf)
    if not -1.0 <= reach <= 1.0:
        return None
    knee = math.acos(reach)
    # The hip in the foot's frame (the inverse transform's translation: -R^T p).
    hy = -(r01 * px + r11 * py + r21 * pz)
    hz = -(r02 * px + r12 * py + r22 * pz)
    k2 = hy * hy + hz * hz
    l = math.sqrt(hy * hy + (hz - ankle) ** 2)
    m = max(-1.0, min(1.0, (k2 - l * l - ankle ** 2) / (2.0 * l * ankle)))
    ankle_roll = math.acos(m) if hy >= 0.0 else -math.acos(m)
    # The orientation left above the ankle roll: R Rx(-ankle_roll) (its translation is not needed).
    ca, sa = math.cos(ankle_roll), math.sin(ankle_roll)
    q00, q01, q02 = r00, r01 * ca - r02 * sa, r01 * sa + r02 * ca
    q10, q11, q12 = r10, r11 * ca - r12 * sa, r11 * sa + r12 * ca
    q21 = r21 * ca - r22 * sa
    hip_yaw = math.atan2(-q01, q11)
    cyw, syw = math.cos(hip_yaw), math.sin(hip_yaw)
    hip_roll = math.atan2(q21, -q01 * syw + q11 * cyw)
    sagittal = math.atan2(q02 * cyw + q12 * syw, q00 * cyw + q10 * syw)  # hip + knee + ankle pitch
    k = math.sin(knee) * calf
    l = -thigh - math.cos(knee) * calf
    m = cyw * ax + syw * ay
    n = math.cos(hip_roll) * az + syw * math.sin(hip_roll) * ax - cyw * math.sin(hip_roll) * ay
    s = (k * n + l * m) / (k * k + l * l)
    c = (n - k * s) / l
    hip_pitch = math.atan2(s, c)
    return hip_yaw, hip_roll, hip_pitch, knee, sagittal - knee - hip_pitch, ankle_roll

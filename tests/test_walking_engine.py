"""The ROBOTIS walking engine and the leg's inverse kinematics (pure: no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evofarm.common import walking_engine as we
from evofarm.robots import darwin_op


def _rot(axis: str, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _sole(q) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of the leg: hip yaw, roll, pitch, knee, ankle pitch, ankle roll."""
    yaw, roll, hip, knee, ankle, ankle_roll = q
    r, p = np.eye(3), np.zeros(3)
    for rot, down in ((_rot("z", yaw) @ _rot("x", roll) @ _rot("y", hip), we.THIGH_MM), (_rot("y", knee), we.CALF_MM),
                      (_rot("y", ankle) @ _rot("x", ankle_roll), we.ANKLE_MM)):
        r = r @ rot
        p = p + r @ np.array([0.0, 0.0, -down])
    return p, r


def test_the_leg_angles_put_the_sole_where_asked():
    rng = np.random.default_rng(3)
    for _ in range(200):
        x, y, z = rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(10, 60)
        roll, pitch, yaw = rng.uniform(-0.2, 0.2, 3)
        p, r = _sole(we.leg_angles(x, y, z, roll, pitch, yaw))
        assert np.allclose(p, [x, y, z - we.LEG_MM], atol=1e-9)
        assert np.allclose(r, _rot("z", yaw) @ _rot("y", pitch) @ _rot("x", roll), atol=1e-12)


def test_a_foot_out_of_reach_has_no_angles_and_the_engine_keeps_its_last():
    assert we.leg_angles(0.0, 0.0, -10.0, 0.0, 0.0, 0.0) is None  # the leg would have to stretch
    engine = we.WalkingEngine(we.GaitParameters(z_offset=0.0, z_move=0.0, z_swap=0.0, x_move=60.0, x_offset=40.0))
    angles = [engine.tick() for _ in range(150)]
    assert all(len(a) == len(we.JOINTS) and all(map(math.isfinite, a)) for a in angles)


def test_the_engine_at_rest_stands_in_the_walk_ready_pose():
    """The engine's standing pose (default offsets, no steps) is the ROBOTIS walk-ready pose the
    evaluations start from, to 0.6 degrees (the hip and ankle rolls: its 5 mm of y offset)."""
    walk_ready = darwin_op.figures()["standing_pose"]["walk_ready"]["angles"]
    angles = we.WalkingEngine(we.GaitParameters(x_move=0.0)).tick()
    for name, a in zip(we.JOINTS, angles):
        assert math.degrees(a) == pytest.approx(math.degrees(walk_ready[name]), abs=0.6), name


def test_a_gait_repeats_every_period_and_starts_in_place():
    """75 ticks of 8 ms make the 600 ms period; the steps come in at the first mid-phase, so the
    first half period steps in place and from the second period on every period is the same."""
    engine = we.WalkingEngine(we.GaitParameters())
    ticks = [engine.tick() for _ in range(4 * 75)]
    assert ticks[75:150] == ticks[150:225] == ticks[225:300]
    assert ticks[:10] != ticks[75:85]  # no forward step yet
    knee_r = [math.degrees(t[we.JOINTS.index("LegLowerR")]) for t in ticks[75:150]]
    knee_l = [math.degrees(t[we.JOINTS.index("LegLowerL")]) for t in ticks[75:150]]
    assert max(knee_r) - min(knee_r) > 20 and max(knee_l) - min(knee_l) > 20  # each leg lifts its foot
    # The left leg swings in the first half of the period, the right in the second.
    assert int(np.argmax(np.abs(knee_l))) < 38 <= int(np.argmax(np.abs(knee_r)))


def test_the_shoulders_swing_against_the_legs_only_when_stepping():
    still = we.WalkingEngine(we.GaitParameters(x_move=0.0))
    walking = we.WalkingEngine(we.GaitParameters(x_move=20.0))
    i = we.JOINTS.index("ShoulderR")
    assert {round(still.tick()[i], 12) for _ in range(150)} == {round(math.radians(-48.345), 12)}
    swing = [math.degrees(walking.tick()[i]) for _ in range(225)][75:]
    assert max(swing) - min(swing) == pytest.approx(2 * 20.0 * 1.5, abs=1.0)  # x_move * arm_swing_gain


def test_balance_moves_the_legs_against_the_gyroscope():
    plain = we.WalkingEngine(we.GaitParameters(balance=False)).tick(0.5, 0.5)
    balanced = we.WalkingEngine(we.GaitParameters(balance=True)).tick(0.5, 0.5)
    moved = {we.JOINTS[i] for i, (a, b) in enumerate(zip(plain, balanced)) if a != b}
    assert moved == {"PelvR", "PelvL", "LegLowerR", "LegLowerL", "AnkleR", "AnkleL", "FootR", "FootL"}

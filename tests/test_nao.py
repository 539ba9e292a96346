"""Seed 000's NAO from primitives: 22 hinges, 4.61 kg, the figures' limits; it stands 20 s in
the seed's crouched pose, its feet carrying its weight."""

import math

import pytest

from evofarm.common.experiment import SimulationSection
from evofarm.robots import ROBOTS
from evofarm.robots.nao import LIMITS
from evofarm.worker.simulation import RobotWorld, p

pytestmark = pytest.mark.sim


def test_the_nao_has_22_hinges_weighs_4_61_kg_and_stands_20_s_crouched():
    model = ROBOTS["nao"]
    world = RobotWorld(SimulationSection(frame_s=0.02), model)
    try:
        n = p.getNumJoints(world.robot, physicsClientId=world.cid)
        mass = sum(p.getDynamicsInfo(world.robot, j, physicsClientId=world.cid)[0] for j in range(-1, n))
        assert n == 22 and len(model.info.servos) == 22
        assert mass == pytest.approx(4.61, rel=0.01)
        pose = model.info.initial_pose("crouch", "down")
        world.start(pose)
        start, _ = world.sense(first=True)
        for _ in range(1000):  # 20 s of 20 ms cycles
            world.command([pose[s] for s in model.info.servos])
            world.step_frame()
            end, readings = world.sense()
    finally:
        world.close()
    assert math.dist(start, end) < 0.01
    assert sum(readings[-2:]) == pytest.approx(mass * 9.81, rel=0.05), "the feet's force sensors carry its weight"


def test_the_limits_are_the_figures_with_the_motion_files_signs():
    deg = {k: (round(math.degrees(lo)), round(math.degrees(hi))) for k, (lo, hi) in LIMITS.items()}
    assert deg["LKneePitch"] == (-1, 130) and deg["LHipPitch"] == (-100, 25) and deg["LAnklePitch"] == (-75, 45)
    assert deg["LHipRoll"] == (-25, 45) and deg["RHipRoll"] == (-45, 25) and deg["LHipYawPitch"] == (-90, 1)

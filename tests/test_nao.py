"""Seed 000's NAO from primitives: 22 hinges, 4.61 kg, the figures' limits; it stands 20 s in
the seed's crouched pose, its feet carrying its weight."""

import math

import numpy as np
import pytest

from evofarm.common.experiment import SimulationSection
from evofarm.robots import ROBOTS
from evofarm.robots.nao import LIMITS
from evofarm.worker.simulation import RobotWorld, p

pytestmark = pytest.mark.sim


def test_the_nao_has_22_hinges_weighs_4_61_kg_and_stands_20_s_crouched():
    from evofarm.common.experiment import load_experiment
    from evofarm.robots import catalog

    model = ROBOTS["nao"]
    world = RobotWorld(load_experiment("nao-walk", catalog()).simulation, model)  # the NAO's servos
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


def test_the_naos_servos_take_a_velocity_each_cycle_that_closes_the_error_in_one():
    """The seed's simulator's servo: each 20 ms cycle a velocity of 50 x (target - angle), held for
    the cycle (servo_update = "frame"): an unloaded head yaw asked 0.05 rad on gets there in one
    cycle; with the law run every 5 ms sub-step it gets two thirds of the way."""
    moved = {}
    for update in ("frame", "step"):
        settings = SimulationSection(frame_s=0.02, substeps=4, servo_gain=50.0, servo_max_velocity=6.14,
                                     servo_acceleration=0.0, servo_update=update)
        world = RobotWorld(settings, ROBOTS["nao"])
        try:
            pose = ROBOTS["nao"].info.initial_pose("crouch", "down")
            world.start(pose)
            before = p.getJointState(world.robot, world.link_of["HeadYaw"], physicsClientId=world.cid)[0]
            world.command([pose[s] + (0.05 if s == "HeadYaw" else 0.0) for s in ROBOTS["nao"].info.servos])
            world.step_frame()
            moved[update] = p.getJointState(world.robot, world.link_of["HeadYaw"], physicsClientId=world.cid)[0] - before
        finally:
            world.close()
    assert moved["frame"] == pytest.approx(0.05, rel=0.05)
    assert 0.55 * 0.05 < moved["step"] < 0.8 * 0.05


def test_the_limits_are_the_figures_with_the_motion_files_signs():
    deg = {k: (round(math.degrees(lo)), round(math.degrees(hi))) for k, (lo, hi) in LIMITS.items()}
    assert deg["LKneePitch"] == (-1, 130) and deg["LHipPitch"] == (-100, 25) and deg["LAnklePitch"] == (-75, 45)
    assert deg["LHipRoll"] == (-25, 45) and deg["RHipRoll"] == (-45, 25) and deg["LHipYawPitch"] == (-90, 1)


def test_the_walking_engines_leg_angles_put_the_naos_feet_where_asked():
    """The engine's inverse kinematics with the NAO's lengths and signs, set on the model's hinges,
    put each sole where the engine asked relative to its hip, turned as asked (the hinges' axes,
    signs and offsets). The feet are level or rolled, as the engine's gaits keep them: a pitched
    foot needs a hip yaw, which the NAO's tilted hip yaw-pitch hinge does not give."""
    from evofarm.common import walking_engine as we

    body = we.NAO
    world = RobotWorld(SimulationSection(frame_s=0.02), ROBOTS["nao"])
    try:
        cid, robot = world.cid, world.robot
        _, torso = p.getBasePositionAndOrientation(robot, physicsClientId=cid)
        for x, y, z, roll, pitch in ((0.0, 0.0, 30.0, 0.0, 0.0), (20.0, -10.0, 40.0, 0.1, 0.0),
                                     (-25.0, 15.0, 55.0, -0.1, 0.0)):
            angles = we.leg_angles(x, y, z, roll, pitch, 0.0, body)
            assert angles[0] == 0.0
            for side, offset in (("R", 0), ("L", 6)):
                for j, a in zip(body.joints[offset:offset + 6], angles):
                    p.resetJointState(robot, world.link_of[j], body.sign[body.joints.index(j)] * a, physicsClientId=cid)
                hip = p.getLinkState(robot, world.link_of[f"{side}HipYawPitch"], physicsClientId=cid)[4]
                ankle, foot = p.getLinkState(robot, world.link_of[f"{side}AnkleRoll"], physicsClientId=cid)[4:6]
                pos, turn = p.multiplyTransforms(*p.invertTransform(hip, torso), ankle, foot)
                r = np.array(p.getMatrixFromQuaternion(turn)).reshape(3, 3)
                sole = np.array(pos) * 1000.0 - r @ [0.0, 0.0, body.ankle_mm]
                assert sole == pytest.approx([x, y, z - body.leg_mm], abs=0.5), side
                assert p.getEulerFromQuaternion(turn) == pytest.approx((roll, pitch, 0.0), abs=1e-3), side
    finally:
        world.close()


def _walk(name_or_exp, trace: bool = False):
    from evofarm.common.experiment import load_experiment
    from evofarm.robots import catalog
    from evofarm.worker.evaluation import Evaluator

    exp = load_experiment(name_or_exp, catalog()) if isinstance(name_or_exp, str) else name_or_exp
    ev = Evaluator(exp)
    try:
        t = exp.template()
        return exp, ev.evaluate(t.start if t.start is not None else t.random(np.random.default_rng(0)).values, trace=trace)
    finally:
        ev.close()


@pytest.fixture(scope="module")
def teaching(tmp_path_factory):
    """The teaching gait (nao-walk) walked once, with its trace."""
    exp, result = _walk("nao-walk", trace=True)
    path = tmp_path_factory.mktemp("nao") / "walk.csv"
    result.traces[0].write_csv(path)
    return result, path


def test_the_teaching_gait_walks_the_nao_forward_for_20_s(teaching):
    result, _ = teaching
    assert result.reason == "time limit" and result.fitness > 1.5
    y = result.traces[0].column("y")
    assert abs(y[-1] - y[0]) < 0.5, "it walks ahead, not aside"


def test_eight_sines_a_servo_fit_the_teaching_gait_and_walk_as_far(teaching, tmp_path):
    """`fit-sines` on the teaching gait's recording: R^2 >= 0.99 for every servo, and the fitted
    genome, faded in from the stand over half a period, walks within 10 % of the gait."""
    import subprocess
    import sys
    from pathlib import Path

    result, trace = teaching
    base = tmp_path / "sines.toml"
    base.write_text('preset = "nao-walk"\n[controller]\nkind = "sines"\ninputs = []\n[sines]\nfade_in_s = 0.38\n')
    fitted = tmp_path / "fit.toml"
    done = subprocess.run([str(Path(sys.executable).with_name("evofarm")), "fit-sines", str(trace), "--experiment", str(base),
                           "--period", "0.76", "--skip", "1.52", "--out", str(fitted)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    r2 = [float(line.split("R^2")[1]) for line in done.stdout.splitlines() if "R^2" in line]
    assert len(r2) == 14 and min(r2) >= 0.99, done.stdout
    _, played = _walk(str(fitted))
    assert played.reason == "time limit" and played.fitness == pytest.approx(result.fitness, rel=0.10)


def test_the_learnt_cpg_walks_as_far_as_its_teaching_gait_and_curves_more_as_the_radius_falls(teaching):
    from dataclasses import replace

    from evofarm.common.experiment import load_experiment
    from evofarm.common.gait import turning
    from evofarm.robots import catalog

    result, _ = teaching
    cpg = load_experiment("nao-cpg", catalog())
    _, straight = _walk(cpg)
    assert straight.reason == "time limit" and straight.fitness == pytest.approx(result.fitness, rel=0.10)
    turns = []
    for radius in (2.0, 1.0):
        _, curved = _walk(replace(cpg, adaptive_cpg=replace(cpg.adaptive_cpg, radius=radius)), trace=True)
        tr = curved.traces[0]
        assert curved.reason == "time limit"
        turns.append(turning(tr.column("time"), tr.rows[:, 2:4], 0.76))
    assert 0 < turns[0] < turns[1], f"degrees per metre at 2 m and 1 m: {turns}"

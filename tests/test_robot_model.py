"""The generated DARwIn-OP URDF: up to date, valid for an independent parser, faithful figures."""

import math

import pytest
from urdf_parser_py.urdf import URDF

from evofarm.robots import darwin_op, urdf_gen


def test_committed_urdf_is_what_the_generator_writes():
    assert darwin_op.urdf_path().read_text() == urdf_gen.generate()
    assert urdf_gen.main(["--check"]) == 0


@pytest.fixture(scope="module")
def model():
    return URDF.from_xml_string(darwin_op.urdf_path().read_text().encode())


def test_independent_parser_reads_21_links_and_20_revolute_joints(model):
    assert len(model.links) == 21
    assert len(model.joints) == 20 and all(j.type == "revolute" for j in model.joints)
    assert {j.name for j in model.joints} == set(darwin_op.info().servos)
    assert model.get_root() == "torso"


def test_total_mass_is_the_robots(model):
    total = sum(link.inertial.mass for link in model.links)
    assert abs(total - 2.9) / 2.9 < 0.10
    assert total == pytest.approx(2.925, abs=0.001)


def test_joint_limits_torque_and_speed_are_the_mx28s(model):
    fig = darwin_op.figures()["joints"]
    for j in model.joints:
        assert j.limit.lower == pytest.approx(fig[j.name]["lower"]) and j.limit.upper == pytest.approx(fig[j.name]["upper"])
        assert j.limit.effort == 2.5 and j.limit.velocity == 5.76


def test_foot_soles_have_the_real_size(model):
    for name in ("foot_l", "foot_r"):
        (col,) = model.link_map[name].collisions
        assert list(col.geometry.size) == pytest.approx([0.105, 0.066, 0.013])
        bottom = col.origin.xyz[2] - 0.013 / 2
        assert bottom == pytest.approx(-0.0335, abs=1e-6)


def test_inertias_are_positive_and_obey_the_triangle_inequality(model):
    import numpy as np

    for link in model.links:
        i = link.inertial.inertia
        m = np.array([[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]])
        ev = np.linalg.eigvalsh(m)
        assert np.all(ev > 0), link.name
        assert ev[0] + ev[1] >= ev[2] * (1 - 1e-9), link.name


def test_arm_poses():
    info = darwin_op.info()
    straight, bent = info.arm_poses["straight"], info.arm_poses["bent"]
    assert straight["ArmLowerR"] == pytest.approx(-math.pi / 2) and straight["ShoulderR"] == 0.0
    assert bent == {k: darwin_op.figures()["standing_pose"]["walk_ready"]["angles"][k] for k in bent}
    lo, hi = info.servo_range["ArmUpperR"]
    assert lo <= straight["ArmUpperR"] <= hi

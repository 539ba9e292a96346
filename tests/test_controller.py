"""The network controller against the textbook form it folds into one product (pure: no simulator)."""

import math

import numpy as np
import pytest

from evofarm.common.controller import CPG_RATE, NetworkController, Wiring
from evofarm.common.experiment import load_experiment
from evofarm.common.robot_info import CPG


def textbook(exp, robot, values, readings_by_name, frames):
    """The controller as the seed describes it: scale each input onto [-1, 1] and clip, feed the
    CPG sin(frame * 0.1 + o_sinus), Euler-step the CTRNN with y, map outputs onto servo ranges."""
    c = exp.controller
    pose = robot.initial_pose(exp.robot.legs, exp.robot.arms)
    servos = [n for n in c.outputs if n != CPG]
    lo = np.array([robot.servo_range[n][0] for n in servos])
    hi = np.array([robot.servo_range[n][1] for n in servos])
    p_init = np.full(len(c.outputs), 0.5)
    slots = [i for i, n in enumerate(c.outputs) if n != CPG]
    p_init[slots] = (np.array([pose[n] for n in servos]) - lo) / (hi - lo)
    net = exp.shape.decode(values, p_init)
    tau, theta, w, v = 1.0 / net.rate, net.theta, net.w, net.v
    y = np.zeros(len(theta))
    o = np.tanh(y + theta)
    targets = []
    for frame in range(frames):
        x = []
        for n in c.inputs:
            if n == CPG:
                phase = o[len(theta) - len(c.outputs) + c.outputs.index(CPG)] if CPG in c.outputs else 0.0
                x.append(math.sin(frame * CPG_RATE + phase))
            else:
                a, b = robot.input_range(n)
                x.append(min(1.0, max(-1.0, (readings_by_name(frame, n) - a) * 2.0 / (b - a) - 1.0)))
        y = y + (w @ np.tanh(y + theta) + v @ np.array(x) - y) / tau
        o = np.tanh(y + theta)
        out = o[len(theta) - len(c.outputs):][slots]
        targets.append(lo + (out + 1.0) / 2.0 * (hi - lo))
    return np.array(targets)


def sensor_values(robot, rng, frames):
    """Readings per frame for every servo and sensor, some beyond their ranges (clipped)."""
    names = (*robot.servos, *robot.sensors)
    spans = {n: robot.input_range(n) for n in names}
    table = {n: rng.uniform(a - 0.2 * (b - a), b + 0.2 * (b - a), frames) for n, (a, b) in spans.items()}
    return lambda frame, n: float(table[n][frame])


@pytest.mark.parametrize("preset", ["darwin-e16", "darwin-e5", "darwin-e10"])
def test_targets_match_the_textbook_network(robots, rng, preset):
    exp = load_experiment(preset, robots)
    robot = robots["darwin-op"]
    values = exp.template().random(rng).values
    read = sensor_values(robot, rng, 40)
    expected = textbook(exp, robot, values, read, 40)
    ctrl = NetworkController(Wiring(exp, robot), values)
    names = (*robot.servos, *robot.sensors)
    got = np.array([ctrl.act(f, [read(f, n) for n in names]).copy() for f in range(40)])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_readings_in_any_order_with_unused_ones_give_the_same_targets(robots, rng):
    exp = load_experiment("darwin-e16", robots)
    robot = robots["darwin-op"]
    values = exp.template().random(rng).values
    read = sensor_values(robot, rng, 30)
    default = (*robot.servos, *robot.sensors)
    shuffled = list(default)
    rng.shuffle(shuffled)
    a, b = NetworkController(Wiring(exp, robot), values), NetworkController(Wiring(exp, robot, shuffled), values)
    for f in range(30):
        ta = a.act(f, [read(f, n) for n in default]).copy()
        tb = b.act(f, [read(f, n) for n in shuffled]).copy()
        np.testing.assert_allclose(tb, ta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.last_inputs, a.last_inputs, rtol=0, atol=1e-12)


def test_a_servo_input_that_is_not_read_reads_its_initial_angle(robots, rng):
    exp = load_experiment("darwin-e16", robots)
    robot = robots["darwin-op"]
    pose = robot.initial_pose(exp.robot.legs, exp.robot.arms)
    values = exp.template().random(rng).values
    read = sensor_values(robot, rng, 30)
    rigid = "AnkleL"  # an input of E16
    held = lambda f, n: pose[n] if n == rigid else read(f, n)  # noqa: E731
    expected = textbook(exp, robot, values, held, 30)
    names = [n for n in (*robot.servos, *robot.sensors) if n != rigid]
    ctrl = NetworkController(Wiring(exp, robot, names), values)
    got = np.array([ctrl.act(f, [read(f, n) for n in names]).copy() for f in range(30)])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    k = exp.controller.inputs.index(rigid)
    lo, hi = robot.input_range(rigid)
    assert ctrl.last_inputs[k] == pytest.approx((pose[rigid] - lo) * 2 / (hi - lo) - 1)

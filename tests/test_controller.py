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


def experiment_with(robots, tmp_path, body):
    path = tmp_path / "exp.toml"
    path.write_text(f'preset = "darwin-e16"\n[controller]\n{body}\n')
    return load_experiment(str(path), robots)


def resting_readings(robot, pose):
    """What a robot standing in its pose reads: its servo angles, gravity, no rotation."""
    values = {n: pose.get(n, 0.0) for n in robot.servos} | {n: 0.0 for n in robot.sensors}
    values["accel_z"] = 9.81
    return [values[n] for n in (*robot.servos, *robot.sensors)]


def test_time_constants_in_seconds_step_by_the_frame_over_tau(robots, rng, tmp_path):
    exp = experiment_with(robots, tmp_path, 'tau_unit = "s"')
    robot = robots["darwin-op"]
    values = exp.template().random(rng).values
    ctrl = NetworkController(Wiring(exp, robot), values)
    tau = values[: exp.shape.n_neurons]
    np.testing.assert_allclose(ctrl.network.rate, exp.simulation.frame_s / tau, rtol=1e-15)
    frames = NetworkController(Wiring(load_experiment("darwin-e16", robots), robot), values)
    np.testing.assert_array_equal(frames.network.rate, 1.0 / tau)
    # and the same network as the textbook's with tau in frames of tau / frame_s
    read = sensor_values(robot, rng, 30)
    as_frames = exp.shape.decode(values, Wiring(exp, robot).p_init, dt=exp.simulation.frame_s)
    names = (*robot.servos, *robot.sensors)
    got = np.array([ctrl.act(f, [read(f, n) for n in names]).copy() for f in range(30)])
    scaled = values.copy()
    scaled[: exp.shape.n_neurons] = tau / exp.simulation.frame_s
    expected = textbook(load_experiment("darwin-e16", robots), robot, scaled, read, 30)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(1.0 / as_frames.rate, tau / exp.simulation.frame_s, rtol=1e-15)


def test_a_random_networks_first_targets_are_the_pose_only_with_centre_crossing(robots, rng, tmp_path):
    robot = robots["darwin-op"]
    centred = experiment_with(robots, tmp_path, 'output_bias = "centre-crossing"')
    logit = load_experiment("darwin-e16", robots)
    pose = robot.initial_pose(logit.robot.legs, logit.robot.arms)
    start = np.array([pose[n] for n in logit.controller.outputs])
    rest = resting_readings(robot, pose)
    worst = {"logit": [], "centred": []}
    for _ in range(20):
        values = logit.template().random(rng).values
        for name, exp in (("logit", logit), ("centred", centred)):
            ctrl = NetworkController(Wiring(exp, robot), values)
            worst[name].append(np.degrees(np.abs(ctrl.act(0, rest) - start)).max())
            if name == "centred":  # the resting state is an equilibrium: still readings, still targets
                for f in range(1, 20):
                    targets = ctrl.act(f, rest)
                np.testing.assert_allclose(targets, start, rtol=0, atol=np.radians(1e-6))
    assert max(worst["centred"]) < 1.0, "every first target within a degree of the pose"
    assert np.median(worst["logit"]) > 10.0, "without it, the resting drive moves a servo by tens of degrees"


def test_an_output_span_moves_each_servo_around_its_pose_within_its_range(robots, rng, tmp_path):
    robot = robots["darwin-op"]
    read = sensor_values(robot, rng, 200)
    names = (*robot.servos, *robot.sensors)
    for span in (20.0, 90.0):
        exp = experiment_with(robots, tmp_path, f"output_span_deg = {span}\nweight = [-50.0, 50.0]")
        pose = robot.initial_pose(exp.robot.legs, exp.robot.arms)
        start = np.array([pose[n] for n in exp.controller.outputs])
        lo = np.array([robot.servo_range[n][0] for n in exp.controller.outputs])
        hi = np.array([robot.servo_range[n][1] for n in exp.controller.outputs])
        ctrl = NetworkController(Wiring(exp, robot), exp.template().random(rng).values)
        first = ctrl.act(0, [read(0, n) for n in names]).copy()
        targets = np.array([ctrl.act(f, [read(f, n) for n in names]).copy() for f in range(1, 200)])
        expected = np.clip(start + np.radians(span) * ctrl.last_outputs, lo, hi)
        np.testing.assert_allclose(targets[-1], expected, rtol=0, atol=1e-12)
        assert np.all(np.abs(targets - start) <= np.radians(span) + 1e-12)
        assert np.all((targets >= lo) & (targets <= hi))
        assert np.degrees(np.abs(targets - start)).max() > 0.9 * span or span > 60, "strong weights reach the span"
        assert np.all(np.abs(first - start) <= np.radians(span) + 1e-12)

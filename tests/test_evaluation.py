"""Real PyBullet (DIRECT) evaluations of the DARwIn-OP: standing, falling, the circle-of-death,
determinism, slopes, traces and recovery from a simulation that blows up."""

import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from evofarm.common import fitness as fit
from evofarm.common.experiment import FitnessSection, load_experiment
from evofarm.worker.evaluation import Evaluator
from evofarm.worker.simulation import SimulationError

pytestmark = pytest.mark.sim


def experiment(robots, name="darwin-e16", version=None, arms=None, **fitness):
    exp = load_experiment(name, robots)
    if version is not None:
        exp = replace(exp, fitness=replace(FitnessSection(version=version), **fitness))
    if arms is not None:
        exp = replace(exp, robot=replace(exp.robot, arms=arms))
    return exp


def still_genome(exp):
    """A genome whose network leaves every servo at its initial position: all weights zero."""
    values = exp.template().random(np.random.default_rng(1)).values
    values[exp.shape.n_neurons + exp.shape.n_hidden :] = 0.0
    return values


def random_genome(exp, seed=3):
    return exp.template().random(np.random.default_rng(seed)).values


@pytest.fixture(scope="module")
def evaluators():
    cache = {}

    def get(exp):
        key = (exp.hash, exp.robot.arms)
        if key not in cache:
            cache[key] = Evaluator(exp)
        return cache[key]

    yield get
    for ev in cache.values():
        ev.close()


@pytest.mark.parametrize("version", ["F1", "F2"])
@pytest.mark.parametrize("arms", ["straight", "bent"])
def test_still_network_stands_for_640_frames(robots, evaluators, version, arms):
    exp = experiment(robots, version=version, arms=arms)
    result = evaluators(exp).evaluate(still_genome(exp), trace=True)
    c = result.components[0]
    assert (c.reason, c.N, c.P) == (fit.TIME_LIMIT, 640, 0)
    z = result.traces[0].column("z")
    assert z.min() > 0.30 and abs(c.delta) < 0.02 and c.Delta < 0.1


@pytest.mark.parametrize("name", ["darwin-e7", "darwin-e16", "darwin-e16-f5"])
def test_still_network_is_ended_by_the_circle_of_death_just_after_1_s(robots, evaluators, name):
    exp = experiment(robots, name)
    c = evaluators(exp).evaluate(still_genome(exp)).components[0]
    assert c.reason == fit.COD and c.P == 1
    assert c.N == 32  # the first frame at or after 1 s (1.024 s)


def test_pushed_over_it_falls_and_is_ended_by_h_min(robots, evaluators):
    exp = experiment(robots, version="F2")
    c = evaluators(exp).evaluate(still_genome(exp), push=(-40.0, 0.0, 0.0), push_frames=8).components[0]
    assert c.reason == fit.FELL and c.P == 1 and c.N < 640


def test_frame_zero_is_the_standing_robot(robots, evaluators):
    exp = experiment(robots, version="F2")
    tr = evaluators(exp).evaluate(still_genome(exp), trace=True).traces[0]
    row = dict(zip(tr.columns, tr.rows[0]))
    assert row["frame"] == 0 and row["time"] == 0.0
    assert abs(row["x"]) < 1e-12 and abs(row["y"]) < 1e-12  # placed with the torso origin at (0, 0)
    assert 0.312 < row["z"] < 0.320  # walk-ready torso origin 0.318 m, settled under load
    assert row["LegLowerR"] == pytest.approx(math.degrees(0.9292), abs=1.0)
    # at rest the accelerometer reads gravity in the 12.9-degree forward-leaning torso frame
    tr_mid = dict(zip(tr.columns, tr.rows[300]))
    lean = math.radians(12.9)
    f = (tr_mid["accel_x"], tr_mid["accel_y"], tr_mid["accel_z"])
    assert math.hypot(*f) == pytest.approx(9.81, abs=0.02)  # specific force of a body at rest
    assert f[0] == pytest.approx(-9.81 * math.sin(lean), abs=0.5)
    assert f[1] == pytest.approx(0.0, abs=0.5)  # the settled servos leave it rolled by ~1.5 deg
    assert f[2] == pytest.approx(9.81 * math.cos(lean), abs=0.3)
    assert math.hypot(tr_mid["gyro_x"], tr_mid["gyro_y"], tr_mid["gyro_z"]) < 0.05


def test_trace_has_the_spec_columns(robots, evaluators):
    exp = experiment(robots)
    result = evaluators(exp).evaluate(random_genome(exp), trace=True)
    tr = result.traces[0]
    assert tr.columns[:5] == ["frame", "time", "x", "y", "z"]
    assert tr.columns[5:25] == list(robots["darwin-op"].servos)
    assert "in_accel_x" in tr.columns and "out_LegLowerR" in tr.columns
    assert len(tr.rows) == result.components[0].N + 1
    assert list(tr.column("frame")) == list(range(len(tr.rows)))


def test_same_genome_gives_bit_identical_fitness_in_one_process(robots, evaluators):
    exp = experiment(robots)
    ev = evaluators(exp)
    a = ev.evaluate(random_genome(exp, 5), trace=True)
    ev.evaluate(random_genome(exp, 6))
    ev.evaluate(still_genome(exp))
    b = ev.evaluate(random_genome(exp, 5), trace=True)
    assert a.components == b.components
    assert np.array_equal(a.traces[0].rows, b.traces[0].rows)


def test_same_genome_gives_bit_identical_fitness_in_a_fresh_process(robots, evaluators):
    exp = experiment(robots)
    here = evaluators(exp).evaluate(random_genome(exp, 7)).fitness
    code = (
        "import numpy as np\n"
        "from evofarm.robots import catalog\n"
        "from evofarm.common.experiment import load_experiment\n"
        "from evofarm.worker.evaluation import Evaluator\n"
        "exp = load_experiment('darwin-e16', catalog())\n"
        "v = exp.template().random(np.random.default_rng(7)).values\n"
        "print(repr(Evaluator(exp).evaluate(v).fitness))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert float(done.stdout.strip().splitlines()[-1]) == here


def test_fitness_and_traces_do_not_depend_on_the_cpus_vector_units():
    """numpy picks tanh and exp kernels, and OpenBLAS its dot kernels, by the vector units it
    finds (AVX2, AVX-512): the same genome gave other fitnesses on other CPUs. A process that
    may use none of them (numpy's baseline, OpenBLAS' generic x86-64 kernels) must give the same
    bits as one that uses all this machine has, for the CTRNN with and without the CPG input."""
    from numpy._core._multiarray_umath import __cpu_dispatch__

    code = (
        "import hashlib, numpy as np\n"
        "from evofarm.robots import catalog\n"
        "from evofarm.common.experiment import load_experiment\n"
        "from evofarm.worker.evaluation import Evaluator\n"
        "for name in ('darwin-e16', 'darwin-e10'):\n"
        "    exp = load_experiment(name, catalog()); ev = Evaluator(exp)\n"
        "    for seed in (1, 2, 3, 4):\n"
        "        r = ev.evaluate(exp.template().random(np.random.default_rng(seed)).values, trace=True)\n"
        "        print(name, seed, r.fitness.hex(), hashlib.sha1(r.traces[0].rows.tobytes()).hexdigest())\n"
    )

    def evaluate(**env):
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                              env={**os.environ, **env})
        assert done.returncode == 0, done.stderr[-2000:]
        return done.stdout.splitlines()

    everything = evaluate()
    assert len(everything) == 8
    assert evaluate(NPY_DISABLE_CPU_FEATURES=" ".join(__cpu_dispatch__), OPENBLAS_CORETYPE="Prescott") == everything


def test_a_blown_up_simulation_raises_and_leaves_a_clean_world(robots, evaluators):
    exp = experiment(robots)
    ev = evaluators(exp)
    baseline = ev.evaluate(random_genome(exp, 9)).components
    bad = random_genome(exp, 9)
    bad[0] = float("nan")  # a time constant no validated genome can have
    with pytest.raises(SimulationError, match="non-finite"):
        ev.evaluate(bad)
    assert ev.evaluate(random_genome(exp, 9)).components == baseline


def test_sloped_ground_evaluates_each_slope_and_takes_the_mean(robots, evaluators):
    exp = load_experiment("darwin-e3", robots)
    exp = replace(exp, simulation=replace(exp.simulation, frames=60))
    result = evaluators(exp).evaluate(still_genome(exp))
    assert result.slopes_deg == (-0.5, 0.0, 0.5) and len(result.components) == 3
    assert result.fitness == pytest.approx(np.mean([c.fitness for c in result.components]))
    assert all(c.N == 60 for c in result.components)
    assert len({c.fitness for c in result.components}) > 1, "a slope changes the physics"
    assert "slopes" in result.to_dict()


def test_servos_respect_the_speed_limit(robots, evaluators):
    exp = experiment(robots, version="F2", h_min=0.0)
    exp = replace(exp, simulation=replace(exp.simulation, frames=200))
    tr = evaluators(exp).evaluate(random_genome(exp, 11), trace=True).traces[0]
    speeds = np.abs(np.diff(np.radians(tr.rows[:, 5:25]), axis=0)) / exp.simulation.frame_s
    assert np.percentile(speeds, 99) <= exp.simulation.servo_max_velocity * 1.05


def test_a_servo_speeds_up_at_its_acceleration_limit_to_its_speed_limit(robots, evaluators):
    """Webots' servo: a target 3 rad away asks for 30 rad/s at P = 10; the arm (no load but its
    own) reaches 12.26 rad/s no sooner than 55 rad/s^2 allows, and no faster."""
    exp = experiment(robots)
    world, s = evaluators(exp).world, exp.simulation
    pose = robots["darwin-op"].initial_pose("walk-ready", "straight")
    world.start(pose)
    j = list(world.servos[i] for i in world.movable).index("ShoulderR")
    targets = [pose[world.servos[i]] for i in world.movable]
    targets[j] += 3.0
    world.drive(targets)
    speeds = []
    for _ in range(10):
        world.step_frame()
        speeds.append(abs(world._v[j]))  # the servo's commanded velocity after each frame
    ramp = [s.servo_acceleration * s.frame_s * (k + 1) for k in range(10)]
    assert all(v <= r + 1e-9 for v, r in zip(speeds, ramp))
    assert speeds[0] == pytest.approx(ramp[0]) and max(speeds) == pytest.approx(s.servo_max_velocity)


def test_hold_servo_keeps_every_servo_a_joint_and_stands(robots, evaluators):
    exp = experiment(robots, version="F2")
    exp = replace(exp, simulation=replace(exp.simulation, hold="servo"))
    ev = evaluators(exp)
    assert len(ev.world.joints) == 20
    c = ev.evaluate(still_genome(exp)).components[0]
    assert (c.reason, c.N) == (fit.TIME_LIMIT, 640)


def test_rigid_servos_read_their_initial_pose(robots, evaluators):
    exp = experiment(robots)
    exp = replace(exp, simulation=replace(exp.simulation, hold="fixed"))
    ev = evaluators(exp)
    assert len(ev.world.joints) == 10  # the ten driven servos of Table 4.2
    # What the world reads each frame (the network's readings): those joints, then the IMU by name.
    assert set(ev.world.sensed[:10]) == set(exp.controller.outputs)
    assert ev.world.sensed[10:] == tuple(robots["darwin-op"].sensors)
    tr = ev.evaluate(random_genome(exp), trace=True).traces[0]
    pose = robots["darwin-op"].initial_pose("walk-ready", "straight")
    for name in ("ArmLowerR", "PelvR", "Head"):
        assert np.allclose(tr.column(name), math.degrees(pose[name]))

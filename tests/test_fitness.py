"""Fitness F1-F5 and termination, against values worked out by hand on synthetic traces."""

import math

import numpy as np
import pytest

from evofarm.common import fitness as fit

FRAME = 0.032


def still(n, k=2):
    return np.zeros((n + 1, k))


def straight_walk(n, step=0.01):
    xy = np.zeros((n + 1, 2))
    xy[:, 0] = np.arange(n + 1) * step
    return xy


def test_straight_walk_f4_by_hand():
    r = fit.score("F4", straight_walk(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert r.Delta == pytest.approx(6.40) and r.delta == pytest.approx(6.40)
    assert (r.N, r.P, r.alpha, r.beta) == (640, 0, 0.0, 0.0)
    assert r.tau == pytest.approx(math.log(640))
    assert r.fitness == pytest.approx(3.5 * 6.4 + 19.25 * 6.4 + 1.4 * math.log(640))


def test_f1_weights():
    r = fit.score("F1", straight_walk(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert r.fitness == pytest.approx(3.0 * 6.4 + 15.0 * 6.4 + 1.4 * math.log(640))


def test_fall_at_frame_k_is_penalised():
    k = 100
    r = fit.score("F2", straight_walk(k, 0.002), still(k), still(k, 10), fit.FELL, FRAME)
    assert (r.N, r.P) == (k, 1)
    assert r.delta == pytest.approx(0.2 - 0.74)
    assert r.fitness == pytest.approx(3.5 * (0.2 - 0.74) + 19.25 * 0.2 + 1.4 * math.log(k))


def test_cod_kill_is_penalised():
    r = fit.score("F3", still(32), still(32), still(32, 10), fit.COD, FRAME)
    assert (r.N, r.P, r.Delta) == (32, 1, 0.0)
    assert r.fitness == pytest.approx(3.5 * -0.74 + 1.4 * math.log(32))


def test_standing_still_gets_only_the_time_reward():
    r = fit.score("F2", still(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert (r.alpha, r.beta, r.delta, r.Delta) == (0.0, 0.0, 0.0, 0.0)
    assert r.fitness == pytest.approx(1.4 * math.log(640))


def knees_moving(n, pieces_moving, amp_deg=1.0):
    """Both knees alternate +-amp in the chosen sixths of the run, still elsewhere."""
    knees = np.zeros((n + 1, 2))
    edges = np.array_split(np.arange(1, n + 1), 6)
    for p, frames in enumerate(edges):
        if p in pieces_moving:
            knees[frames, 0] = np.where(frames % 2 == 0, amp_deg, 0.0)
            knees[frames[-1], 0] = 0.0  # back at rest, so no step spills into the next piece
    return knees


def test_knee_moving_in_five_of_six_pieces_gives_no_reward():
    knees = knees_moving(600, {0, 1, 2, 3, 5})
    r = fit.score("F2", still(600), knees, np.radians(knees), fit.TIME_LIMIT, FRAME)
    assert (r.alpha, r.beta) == (0.0, 0.0)


def test_knee_moving_in_all_pieces_gives_beta_and_alpha_by_formula():
    n = 600
    knees = knees_moving(n, set(range(6)), amp_deg=1.0)
    driven = np.radians(knees)  # the driven servos are just the two knees here
    r = fit.score("F2", still(n), knees, driven, fit.TIME_LIMIT, FRAME)
    effort = float(np.abs(np.diff(driven, axis=0)).sum())
    steps = int(np.count_nonzero(np.diff(knees[:, 0])))
    assert effort == pytest.approx(steps * math.radians(1.0), rel=1e-12) and steps > 500
    assert r.beta == 1.0
    assert r.alpha == pytest.approx(n * (300 - (effort - 1.5)) / (300 * 640))
    assert r.fitness == pytest.approx(2.0 * r.alpha + 4.0 + 1.4 * math.log(n))


def test_tiny_knee_movement_below_a_quarter_degree_per_piece_gives_nothing():
    knees = knees_moving(600, set(range(6)), amp_deg=0.001)  # 50 steps of 0.001 deg = 0.05 deg per piece
    r = fit.score("F2", still(600), knees, np.radians(knees), fit.TIME_LIMIT, FRAME)
    assert r.beta == 0.0


def test_f4_and_f5_differ_on_a_back_and_forth_path():
    n = 640
    xy = np.zeros((n + 1, 2))
    xy[1::2, 0] = 0.05  # 5 cm forward on odd frames, back on even ones
    f4 = fit.score("F4", xy, still(n), still(n, 10), fit.TIME_LIMIT, FRAME)
    f5 = fit.score("F5", xy, still(n), still(n, 10), fit.TIME_LIMIT, FRAME)
    assert f4.Delta == pytest.approx(0.05 * n)
    # F5 samples at the first frame at or after every half second: ceil(k * 15.625)
    marks = [0] + [math.ceil(k * 0.5 / FRAME - 1e-9) for k in range(1, 41)]
    assert marks[:4] == [0, 16, 32, 47] and marks[-1] == 625
    marks.append(640)
    expected = sum(abs(xy[b, 0] - xy[a, 0]) for a, b in zip(marks, marks[1:]))
    assert f5.Delta == pytest.approx(expected)
    assert f5.Delta < f4.Delta / 10
    assert f4.delta == f5.delta == 0.0


def test_f5_equals_f4_on_a_straight_walk_path_length():
    xy = straight_walk(640)
    f4 = fit.score("F4", xy, still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    f5 = fit.score("F5", xy, still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert f5.Delta == pytest.approx(f4.Delta)


def test_slope_aggregation():
    a = fit.score("F2", straight_walk(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    b = fit.score("F2", still(640), still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    assert fit.aggregate([a, b], "mean") == pytest.approx((a.fitness + b.fitness) / 2)
    assert fit.aggregate([a, b], "min") == b.fitness


def test_termination_criteria():
    t = fit.Termination(h_min=0.27, cod_speed=0.05, cod_start_s=1.0, frame_s=FRAME, frames=640)
    assert t.check(5, 0.0, 0.0, 0.26, 0.0, 0.0) == fit.FELL
    assert t.check(31, 0.0, 0.0, 0.30, 0.0, 0.0) is None  # 0.992 s: before the circle-of-death
    assert t.check(32, 0.0, 0.0, 0.30, 0.0, 0.0) == fit.COD  # 1.024 s, still at the start
    assert t.check(32, 0.06, 0.0, 0.30, 0.0, 0.0) is None  # outside the 5.12 cm circle
    assert t.check(640, 1.5, 0.0, 0.30, 0.0, 0.0) == fit.TIME_LIMIT
    no_cod = fit.Termination(h_min=0.0, cod_speed=0.0, cod_start_s=1.0, frame_s=FRAME, frames=640)
    assert no_cod.check(320, 0.0, 0.0, 0.01, 0.0, 0.0) is None


def test_delta_as_run_sums_one_frames_step_every_half_second():
    # 640 frames of 1 cm: the formula's Delta is 6.4 m; the seed's code added the step of frames
    # 16, 32, 47, 63, ... (the first at or after each half second): 40 of them in 20.48 s.
    xy = straight_walk(640)
    formula = fit.score("F4", xy, still(640), still(640, 10), fit.TIME_LIMIT, FRAME)
    as_run = fit.score("F4", xy, still(640), still(640, 10), fit.TIME_LIMIT, FRAME, "as-run")
    assert formula.Delta == pytest.approx(6.4)
    assert as_run.Delta == pytest.approx(40 * 0.01)
    assert as_run.delta == formula.delta and as_run.tau == formula.tau
    assert formula.fitness - as_run.fitness == pytest.approx(19.25 * (6.4 - 0.4))
    # a step between two marks counts for nothing; one on a mark counts in full
    jump = still(640)
    jump[300:, 0] = 0.5  # frame 300 is no mark
    assert fit.as_run_distance(jump, FRAME) == 0.0
    jump[:, 0], jump[313:, 0] = 0.0, 0.5  # frame 313 = ceil(10 s / 0.032 s) is one
    assert fit.as_run_distance(jump, FRAME) == pytest.approx(0.5)


def test_delta_as_run_is_a_setting_of_the_experiments_fitness(robots, tmp_path):
    from evofarm.common.experiment import load_experiment

    path = tmp_path / "e.toml"
    path.write_text('preset = "darwin-e16"\n[fitness]\ndelta = "as-run"\n')
    exp = load_experiment(str(path), robots)
    record = fit.Record(np.column_stack([straight_walk(640), np.full(641, 0.3)]), still(640, 20),
                        np.array([8, 9]), np.arange(10), fit.TIME_LIMIT, FRAME)
    robot = robots["darwin-op"]
    assert fit.fitness_for(exp, robot)(record).Delta == pytest.approx(0.4)
    assert fit.fitness_for(load_experiment("darwin-e16", robots), robot)(record).Delta == pytest.approx(6.4)


def upright_record(n, xy, reason, touch=None):
    positions = np.column_stack([xy, np.full(n + 1, 0.3)])
    return fit.Record(positions, still(n, 20), np.array([8, 9]), np.arange(10), reason, FRAME, touch)


def test_upright_pays_each_second_up_and_the_distance_from_the_start():
    walk = fit.FITNESSES["upright"](upright_record(640, straight_walk(640, 0.005), fit.TIME_LIMIT))
    assert walk.upright_s == pytest.approx(20.48) and walk.distance == pytest.approx(3.2)
    assert walk.fitness == pytest.approx(20.48 + 10 * 3.2) and walk.P == 0
    stand = fit.FITNESSES["upright"](upright_record(640, still(640), fit.TIME_LIMIT))
    assert stand.fitness == pytest.approx(20.48)
    # a lunge of 1 m that falls at 2 s is worth less than standing: the fall costs the seed's 0.74 m
    lunge = fit.FITNESSES["upright"](upright_record(62, straight_walk(62, 1 / 62), fit.FELL))
    assert lunge.fitness == pytest.approx(62 * FRAME + 10 * (1.0 - 0.74)) and lunge.fitness < stand.fitness


def test_stepping_pays_the_steps_of_the_foot_that_steps_least():
    lifts = "1" * 10 + ("0" * 5 + "1" * 10) * 8  # 8 lifts of 0.16 s
    n = len(lifts) - 1
    both = contacts_of(lifts, lifts[8:] + "1" * 8)  # the right foot lifts later: never both at once
    one = contacts_of(lifts, "1" * (n + 1))
    r = fit.FITNESSES["stepping"](upright_record(n, still(n), fit.TIME_LIMIT, both))
    assert r.steps == (8, 8) and r.fitness == pytest.approx(n * FRAME + 8)
    r = fit.FITNESSES["stepping"](upright_record(n, still(n), fit.TIME_LIMIT, one))
    assert r.steps == (8, 0) and r.fitness == pytest.approx(n * FRAME)
    with pytest.raises(ValueError, match="contacts"):
        fit.FITNESSES["stepping"](upright_record(n, still(n), fit.TIME_LIMIT))


def contacts_of(*feet):
    return np.array([[int(c) for c in col] for col in zip(*feet)], dtype=float)


def test_unloaded_servos_follow_a_target_by_the_servo_law():
    from evofarm.common.experiment import SimulationSection

    s = SimulationSection()  # gain 10, 12.26 rad/s, 55 rad/s^2, 2 sub-steps of 16 ms
    q = fit.servo_follow(np.full((3, 1), 0.01), [0.0], s)
    # small errors: the acceleration limit binds first (0.88 rad/s a sub-step), then the P law
    v1 = min(10 * 0.01, 55 * 0.016)
    q1 = v1 * 0.016
    v2 = min(10 * (0.01 - q1), v1 + 55 * 0.016)
    assert q[0, 0] == pytest.approx(q1 + v2 * 0.016)
    far = fit.servo_follow(np.full((40, 1), 3.0), [0.0], s)
    assert np.all(np.diff(far[:, 0]) <= 12.26 * 0.032 + 1e-12) and far[-1, 0] == pytest.approx(3.0, abs=1e-3)


@pytest.mark.sim
def test_the_robotis_gait_played_through_e16s_servos_walks_and_is_the_imitations_best(robots, tmp_path):
    """The teacher's targets as a keyframed motion of E16's ten servos (straight arms, the others
    held): it walks, and the imitation fitness scores it near its ceiling; standing in the pose
    scores under half of that."""
    from dataclasses import replace

    from evofarm.common.experiment import E16_DRIVEN, experiment_from_dict, load_experiment
    from evofarm.worker.evaluation import Evaluator

    robot = robots["darwin-op"]
    pose = robot.initial_pose("walk-ready", "straight")
    targets = fit.teacher_targets(pose, E16_DRIVEN, 640, FRAME, "darwin-op")
    played = experiment_from_dict({
        "robot": {"arms": "straight"}, "controller": {"kind": "keyframes", "inputs": [], "outputs": list(E16_DRIVEN)},
        "keyframes": {"times": [k * FRAME for k in range(640)], "angles": targets.ravel().tolist()},
        "fitness": {"version": "imitation"}}, robots)
    ev = Evaluator(played)
    result = ev.evaluate(played.template().random(np.random.default_rng(0)).values)
    ev.close()
    r = result.components[0]
    assert r.reason == fit.TIME_LIMIT and r.distance > 1.4
    assert r.imitation > 0.95 and r.fitness > 0.95 * 640 * FRAME
    e16 = load_experiment("darwin-e16", robots)
    imitation = fit.fitness_for(replace(e16, fitness=replace(e16.fitness, version="imitation")), robot)
    driven = np.array([robot.servos.index(n) for n in E16_DRIVEN])
    still = np.tile([pose[n] for n in robot.servos], (641, 1))
    standing = imitation(fit.Record(np.zeros((641, 3)), still, driven[:1], driven, fit.TIME_LIMIT, FRAME))
    assert standing.imitation < 0.5


@pytest.mark.sim
def test_the_feet_contacts_reach_a_fitness_that_reads_them_without_a_trace(robots, tmp_path):
    from evofarm.common.experiment import load_experiment
    from evofarm.worker.evaluation import Evaluator

    path = tmp_path / "e.toml"
    path.write_text('preset = "darwin-e16-upright"\n[fitness]\nversion = "stepping"\n')
    exp = load_experiment(str(path), robots)
    ev = Evaluator(exp)
    result = ev.evaluate(exp.template().random(np.random.default_rng(3)).values)
    ev.close()
    r = result.components[0]
    assert len(r.steps) == 2 and r.fitness == pytest.approx(r.upright_s + min(r.steps))


def test_every_fitness_that_states_bounds_holds_a_still_robot_and_the_seeds_walkers_within_them():
    for name, fitness in fit.FITNESSES.items():
        bounds = getattr(fitness, "bounds", None)
        if bounds is None:
            continue
        lo, hi = bounds(640, 0.032)
        assert lo <= 0.0 < 20.48 <= hi < 1e5, (name, lo, hi)  # 20.48: up the whole 640 frames
    lo, hi = fit.FITNESSES["F4"].bounds(640, 0.032)
    assert lo == -3.5 * fit.PENALTY_M and hi > 3.5 * 4.62 + 19.25 * 5.65

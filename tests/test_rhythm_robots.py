"""Seed 003's robots, controller and fitness on real PyBullet: each quadruped stands for the 37 s
of the training schedule with its servos at rest, its hip at 1 m; the auditory weights stay
frozen at the maximum; an evaluation reports F and its terms, the same in a fresh process."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from evofarm.common.experiment import load_experiment
from evofarm.common.mutation import ConservativeGaussMutator
from evofarm.common.rhythm import Schedule, TRAINING
from evofarm.robots import ROBOTS, catalog
from evofarm.worker.evaluation import Evaluator
from evofarm.worker.simulation import RobotWorld, p

pytestmark = pytest.mark.sim

PLANS = ("rhythm-radial-1dof", "rhythm-radial-2dof", "rhythm-bilateral-2dof")


@pytest.mark.parametrize("name", PLANS)
def test_each_quadruped_stands_still_for_37_s_with_its_servos_at_rest_and_its_hip_at_1_m(name):
    exp = load_experiment(name, catalog())
    model = ROBOTS[name]
    world = RobotWorld(exp.simulation, model)
    try:
        world.start(dict(model.info.base_pose))
        start, _ = world.sense(first=True)
        for _ in range(Schedule.of(TRAINING).steps):
            world.drive([0.0] * len(world.joints))
            world.step_frame()
            end, readings = world.sense()
        hips = [p.getLinkState(world.robot, world.link_of[s], physicsClientId=world.cid)[4][2]
                for s in model.servos if s.startswith("Hip")]
    finally:
        world.close()
    assert np.hypot(end[0] - start[0], end[1] - start[1]) < 0.01 and abs(end[2] - start[2]) < 0.01
    assert all(abs(h - 1.0) < 0.05 for h in hips), hips
    assert readings[-4:] == [1.0] * 4, "every foot on the ground"
    assert len(model.servos) == (8 if "1dof" in name else 12)


def test_the_auditory_weights_are_frozen_at_the_maximum():
    exp = load_experiment("rhythm-radial-1dof", catalog())
    t = exp.template()
    assert len(t.lo) == 45 + 3 and t.mutable.sum() == 45
    g = t.random(np.random.default_rng(0))
    assert np.all(g.values[-3:] == 1.0)
    (child,) = ConservativeGaussMutator(rate=1.0).many([g], np.random.default_rng(1))
    assert np.all(child.values[-3:] == 1.0) and not np.array_equal(child.values[:45], g.values[:45])


def test_an_evaluation_reports_f_and_its_terms_the_same_in_a_fresh_process():
    exp = load_experiment("rhythm-radial-1dof", catalog())
    v = exp.template().random(np.random.default_rng(3)).values
    r = Evaluator(exp).evaluate(v)
    c = r.components[0].to_dict()
    assert c["N"] == 1480 and r.fitness == pytest.approx(c["f_r"] * c["f_e"] * c["f_m"])
    assert 0 <= c["f_r"] <= 1 and 0 < c["f_e"] <= 1 and 0 <= c["f_m"] <= 1 and c["steps_0"] > 0
    code = ("import numpy as np\nfrom evofarm.robots import catalog\nfrom evofarm.common.experiment import load_experiment\n"
            "from evofarm.worker.evaluation import Evaluator\nexp = load_experiment('rhythm-radial-1dof', catalog())\n"
            "print(repr(Evaluator(exp).evaluate(exp.template().random(np.random.default_rng(3)).values).fitness))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert float(done.stdout.split()[-1]) == r.fitness
    no_move = load_experiment("rhythm-1dof-no-move", catalog())
    c2 = Evaluator(no_move).evaluate(v).components[0].to_dict()
    assert c2["fitness"] == pytest.approx(c["f_r"] * c["f_e"]) and c2["f_m"] == c["f_m"]


def test_a_farm_evolves_rhythm_radial_1dof_for_3_generations_and_replays_its_footprints(tmp_path):
    """The preset with a population of 9 (the suite's time): 19 + 2 x 10 evaluations."""
    import json
    from pathlib import Path

    from .farm_helpers import endpoint, free_port

    evofarm = str(Path(sys.executable).with_name("evofarm"))
    run_dir = tmp_path / "r"
    small = tmp_path / "small.toml"
    small.write_text('preset = "rhythm-radial-1dof"\n[evolution]\nrows = 3\ncols = 3\n')
    done = subprocess.run([evofarm, "run", str(small), "--max-tournaments", "3", "--workers", "2", "--seed", "2",
                           "--run-dir", str(run_dir), "--no-dashboard", "--listen", endpoint(free_port())],
                          capture_output=True, text=True, timeout=400, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "3 generations reached" in done.stdout
    population = json.loads(subprocess.run([evofarm, "export", str(run_dir), "--population"], capture_output=True,
                                           text=True).stdout)
    assert population["evaluations"] == 19 + 2 * 10 and len(population["cells"]) == 19
    replayed = subprocess.run([evofarm, "replay", str(run_dir), "--json", "--footprints", str(tmp_path / "fp")],
                              capture_output=True, text=True, timeout=120)
    assert replayed.returncode == 0, replayed.stderr[-2000:]
    summary = json.loads(replayed.stdout)
    assert summary["fitness"] == summary["stored_fitness"] and {"f_r", "f_e", "f_m"} <= set(summary)
    for name in ("training", "slow", "silence"):
        assert (tmp_path / "fp" / f"footprints-{name}.png").read_bytes()[:4] == b"\x89PNG"

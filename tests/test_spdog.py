"""Seed 001 on real PyBullet: the spDog stands, its standard trot (Table 1's CPG) walks forward
without falling, and the ES on a real farm resumes after kill -9 to an unbroken run's population."""

from __future__ import annotations

import numpy as np
import pytest

from evofarm.common.experiment import load_experiment
from evofarm.robots import ROBOTS, catalog
from evofarm.worker.evaluation import Evaluator
from evofarm.worker.simulation import RobotWorld

pytestmark = pytest.mark.sim


def test_the_spdog_stands_still_for_20_s_on_its_four_feet():
    exp = load_experiment("spdog-trot", catalog())
    model = ROBOTS["spdog"]
    world = RobotWorld(exp.simulation, model)
    try:
        world.start(dict(model.info.base_pose))
        start, _ = world.sense(first=True)
        for _ in range(exp.simulation.frames):
            world.drive([0.0] * len(world.joints))
            world.step_frame()
            end, readings = world.sense()
    finally:
        world.close()
    assert np.allclose(start, end, atol=0.01) and readings[-4:] == [1.0] * 4


def test_the_standard_trot_walks_forward_without_falling():
    exp = load_experiment("spdog-trot", catalog())
    ev = Evaluator(exp)
    result = ev.evaluate(exp.template().start, trace=True)
    c = result.components[0]
    assert c.reason == "time limit" and c.N == exp.simulation.frames
    assert c.fitness > 0.2, c.text()
    hips = [result.traces[0].column(f"out_{h}") for h in ("HipLF", "HipRF", "HipLH", "HipRH")]  # the CPG's commands
    together = np.corrcoef(hips[0][200:], hips[3][200:])[0, 1]
    apart = np.corrcoef(hips[0][200:], hips[1][200:])[0, 1]
    assert together > 0.99 and apart < -0.8, "a trot: diagonal legs together, the others in anti-phase"


def test_the_es_on_a_farm_killed_mid_generation_resumes_to_an_unbroken_runs_population(tmp_path):
    from .farm_helpers import killed_and_resumed

    exp = tmp_path / "es.toml"
    exp.write_text('preset = "spdog-trot-es"\n[evolution]\nrows = 2\ncols = 2\noffspring = 4\n[simulation]\nframes = 100\n')
    resumed, unbroken = killed_and_resumed(tmp_path, exp, generations=4, kill_at_results=4 + 4 + 4 + 2, total=4 + 4 * 4)
    assert resumed == unbroken

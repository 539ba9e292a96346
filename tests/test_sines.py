"""Seed 000's sum of sines: a sum of harmonics is fitted exactly; a gait-like periodic motion
to R^2 >= 0.99 with 8 terms."""

import math

import numpy as np
import pytest

from evofarm.common import sines


def test_a_sum_of_harmonics_is_recovered_exactly():
    t = np.arange(0, 6, 0.02)
    w = 2 * math.pi / 0.6
    q = 0.3 + 0.5 * np.sin(w * t + 0.4) - 0.2 * np.cos(3 * w * t)
    params, r2 = sines.fit(t, q, w)
    assert params.shape == (8, 3) and r2 == pytest.approx(1.0)
    assert params[0][0] * math.sin(params[0][2]) == pytest.approx(0.3)
    assert params[1][:2] == pytest.approx([0.5, w]) and params[1][2] == pytest.approx(0.4)
    assert params[3][0] == pytest.approx(0.2) and params[2][0] == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(sines.evaluate(params, t), q)


def test_a_knee_like_periodic_motion_fits_to_r2_099_with_8_terms():
    t = np.arange(0, 10, 0.02)
    phase = (t / 0.6) % 1.0
    knee = 1.0 + 0.4 * np.where(phase < 0.4, np.sin(np.pi * phase / 0.4) ** 2, 0.0)  # lifted in swing only
    params, r2 = sines.fit(t, knee, 2 * math.pi / 0.6)
    assert r2 >= 0.99
    assert sines.fit(t, knee, 2 * math.pi / 0.6, terms=2)[1] < r2, "fewer terms fit worse"


def test_fit_sines_writes_an_experiment_whose_start_genome_is_the_fit(tmp_path):
    """A recorded motion (a trace CSV of sums of harmonics, in degrees) fitted by the command:
    R^2 1 for every servo, and the written experiment's start genome plays the motion back."""
    import subprocess
    import sys
    from pathlib import Path

    from evofarm.common.experiment import load_experiment
    from evofarm.common.sines_controller import SinesController, SinesWiring
    from evofarm.robots import catalog
    from tests.trace_helpers import write_trace

    base = tmp_path / "sines.toml"
    base.write_text('preset = "darwin-walk"\n[controller]\nkind = "sines"\ninputs = []\n')
    exp = load_experiment(str(base), catalog())
    t = np.arange(0, 8, exp.simulation.frame_s)
    w = 2 * math.pi / 0.6
    motion = {s: 0.1 * (k + 1) + 0.2 * np.sin(w * t + k) + 0.05 * np.cos(2 * w * t) for k, s in enumerate(exp.controller.outputs)}
    trace = write_trace(tmp_path / "walk.csv", t, motion)
    fitted = tmp_path / "fitted.toml"
    done = subprocess.run([str(Path(sys.executable).with_name("evofarm")), "fit-sines", str(trace), "--experiment", str(base),
                           "--period", "0.6", "--out", str(fitted)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("R^2 1.0000") == len(exp.controller.outputs)
    again = load_experiment(str(fitted), catalog())
    assert len(again.sines.start) == 3 * 8 * len(exp.controller.outputs)
    robot = catalog()[again.robot.name]
    ctrl = SinesController(SinesWiring(again, robot), again.template().start)
    for frame in (0, 7, 50):
        targets = ctrl.act(frame, [])
        expected = [np.clip(motion[s][frame], *robot.servo_range[s]) for s in again.controller.outputs]
        assert np.allclose(targets, expected, atol=1e-6)

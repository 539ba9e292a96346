"""The keyframes controller: linear interpolation between keyframes at the control cycle, the
loop's wrap back to the first keyframe, the last one held, targets clipped to the servos'
ranges; `record-keyframes` turns a replay's trace into a motion that plays the recorded
controller's commands back (the walking engine's gait walks again, open loop)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evofarm.common.errors import ConfigError
from evofarm.common.experiment import load_experiment
from evofarm.robots import catalog
from evofarm.worker.evaluation import Evaluator

EVOFARM = str(Path(sys.executable).with_name("evofarm"))
BASE = 'preset = "darwin-walk"\n[controller]\nkind = "keyframes"\ninputs = []\noutputs = ["LegUpperR", "LegUpperL"]\n'


def experiment(tmp_path, keyframes: str):
    path = tmp_path / "kf.toml"
    path.write_text(BASE + "[keyframes]\n" + keyframes)
    return load_experiment(str(path), catalog())


def controller(exp):
    from evofarm.common.controller import CONTROLLERS

    robot = catalog()[exp.robot.name]
    _, make = CONTROLLERS.lookup(exp.controller.kind).maker(exp, robot, robot.servos)
    return make(np.zeros(0))


def test_targets_are_interpolated_between_keyframes_wrap_with_the_loop_and_are_clipped(tmp_path):
    exp = experiment(tmp_path, "times = [0.0, 0.32, 0.64]\nangles = [0.0, 0.0, 0.4, -0.4, 0.2, -9.0]\nloop_s = 0.96\n")
    c = controller(exp)  # frames of 32 ms: keyframes at frames 0, 10, 20; the loop's end at 30
    assert c.act(0, None).tolist() == [0.0, 0.0]
    assert c.act(5, None) == pytest.approx([0.2, -0.2])
    assert c.act(10, None) == pytest.approx([0.4, -0.4])
    lo = catalog()["darwin-op"].servo_range["LegUpperL"][0]
    assert c.act(20, None) == pytest.approx([0.2, lo]), "clipped to the servo's range"
    assert c.act(25, None) == pytest.approx([0.1, lo]), "the wrap: back to the first keyframe (-4.5, clipped)"
    assert c.act(30, None) == pytest.approx([0.0, 0.0]) and c.act(35, None) == pytest.approx([0.2, -0.2])
    once = controller(experiment(tmp_path, "times = [0.0, 0.32]\nangles = [0.0, 0.0, 0.4, -0.4]\nspeed = 2.0\n"))
    assert once.act(5, None) == pytest.approx([0.4, -0.4]) and once.act(99, None) == pytest.approx([0.4, -0.4])
    pose = controller(experiment(tmp_path, ""))  # no keyframes: the initial pose, held
    assert pose.act(0, None) == pytest.approx([pose.pose["LegUpperR"], pose.pose["LegUpperL"]])


@pytest.mark.parametrize("keyframes, field", [
    ("times = [0.1, 0.2]\nangles = [0.0, 0.0, 0.0, 0.0]\n", "keyframes.times"),
    ("times = [0.0, 0.2, 0.2]\nangles = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n", "keyframes.times"),
    ("times = [0.0, 0.2]\nangles = [0.0, 0.0, 0.0]\n", "keyframes.angles"),
    ("times = [0.0, 0.2]\nangles = [0.0, 0.0, 0.0, 0.0]\nloop_s = 0.2\n", "keyframes.loop_s"),
])
def test_a_motion_that_does_not_fit_is_refused_by_name(tmp_path, keyframes, field):
    with pytest.raises(ConfigError) as err:
        experiment(tmp_path, keyframes)
    assert err.value.field == field


def test_a_recorded_gait_plays_back_the_commands_it_was_recorded_from(tmp_path):
    engine = load_experiment("darwin-walk", catalog())
    ev = Evaluator(engine)
    walked = ev.evaluate(engine.template().random(np.random.default_rng(0)).values, trace=True)
    ev.close()
    trace = tmp_path / "walk.csv"
    walked.traces[0].write_csv(str(trace))
    outputs = engine.controller.outputs
    base = tmp_path / "base.toml"
    base.write_text(f'preset = "darwin-walk"\n[controller]\nkind = "keyframes"\ninputs = []\noutputs = {list(outputs)}\n'
                    .replace("'", '"'))
    recorded = tmp_path / "recorded.toml"
    done = subprocess.run([EVOFARM, "record-keyframes", str(trace), "--experiment", str(base), "--out", str(recorded)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert f"640 keyframes of {len(outputs)} servos ({len(outputs)} commanded targets" in done.stdout
    exp = load_experiment(str(recorded), catalog())
    ev = Evaluator(exp)
    played = ev.evaluate(np.zeros(0), trace=True)
    ev.close()
    a = np.column_stack([walked.traces[0].column(f"out_{s}") for s in outputs])
    b = np.column_stack([played.traces[0].column(f"out_{s}") for s in outputs])
    assert np.max(np.abs(a[1:] - b[1:])) < 1e-5, "every frame's command, to the trace's precision"
    assert played.reason == "time limit" and played.fitness == pytest.approx(walked.fitness, rel=0.05)
    bad = subprocess.run([EVOFARM, "record-keyframes", str(trace), "--experiment", str(base), "--skip", "99",
                          "--out", str(recorded)], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--skip" in bad.stderr and "Traceback" not in bad.stderr

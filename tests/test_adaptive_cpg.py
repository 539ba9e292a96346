"""Seed 000's adaptive-frequency oscillators, without a robot: one oscillator learns a sine's
frequency and keeps it; a pool of four learns the frequencies and amplitudes of a signal."""

import math

import pytest

from evofarm.common.adaptive_cpg import AdaptivePool, components


def test_one_oscillator_learns_a_sines_frequency_and_keeps_it_when_the_input_stops():
    pool = AdaptivePool([25.0], eta=0.0)  # no amplitude learning: the oscillator is driven by the sine itself
    t = pool.run(lambda t: math.sin(30.0 * t), 300.0, 1e-3)
    assert pool.omega[0] == pytest.approx(30.0, rel=0.01)
    pool.run(None, 60.0, 1e-3, t)
    assert pool.omega[0] == pytest.approx(30.0, rel=0.01)


def test_four_oscillators_learn_the_frequencies_and_amplitudes_of_a_signal():
    signal = lambda t: 0.8 * math.sin(15 * t) + math.cos(30 * t) - 1.4 * math.sin(45 * t) - 0.5 * math.cos(60 * t)
    pool = AdaptivePool([12.0, 27.0, 42.0, 57.0])
    t = pool.run(signal, 400.0, 1e-3)  # the frequencies lock
    pool.run(signal, 30.0, 1e-4, t)  # the amplitudes settle (Euler at 1 ms cuts fast ones short)
    learnt = components(pool)
    for (w, a), (w0, a0) in zip(learnt, [(15, 0.8), (30, 1.0), (45, 1.4), (60, 0.5)]):
        assert w == pytest.approx(w0, rel=0.01) and a == pytest.approx(a0, rel=0.05), learnt


def test_the_pools_couple_as_the_seed_does_along_each_leg_the_hips_and_to_the_other_sides_hip():
    from evofarm.common.cpg_controller import parents
    from evofarm.common.walking_engine import NAO

    ref = dict(zip(NAO.joints, (NAO.joints[i] for i in parents(NAO.joints))))
    assert ref["RHipYawPitch"] == "RHipYawPitch" and ref["LHipYawPitch"] == "RHipYawPitch"
    assert [ref[f"L{j}"] for j in ("HipRoll", "HipPitch", "KneePitch", "AnklePitch", "AnkleRoll")] == [
        "LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch"]
    assert ref["RShoulderPitch"] == "LHipPitch" and ref["LShoulderPitch"] == "RHipPitch"


def test_learn_cpg_teaches_a_recorded_motion_that_the_controller_plays_back(tmp_path):
    """A recorded motion (a trace CSV: three servos' sines of one period with offsets and phases)
    taught by the command: R^2 1 for each servo, the base frequency learnt, and the written
    experiment's controller plays the motion from the trace's time 0 (the period learnt starts
    between frames)."""
    import subprocess
    import sys
    from pathlib import Path

    import numpy as np

    from evofarm.common.cpg_controller import CpgController, CpgWiring
    from evofarm.common.experiment import load_experiment
    from evofarm.robots import catalog
    from tests.trace_helpers import write_trace

    base = tmp_path / "cpg.toml"
    base.write_text('preset = "darwin-walk"\n[controller]\nkind = "adaptive-cpg"\ninputs = []\n'
                    'outputs = ["LegUpperR", "LegLowerR", "AnkleR"]\n')
    exp = load_experiment(str(base), catalog())
    period, t = 0.6, np.arange(0, 4, exp.simulation.frame_s)
    w = 2 * math.pi / period
    motion = {"LegUpperR": 0.1 + 0.2 * np.sin(w * t), "LegLowerR": 0.6 + 0.25 * np.sin(w * t + 1.0),
              "AnkleR": 0.1 * np.sin(w * t + 2.0)}
    trace = write_trace(tmp_path / "walk.csv", t, motion)
    taught = tmp_path / "taught.toml"
    done = subprocess.run([str(Path(sys.executable).with_name("evofarm")), "learn-cpg", str(trace), "--experiment",
                           str(base), "--period", str(period), "--skip", "1.2", "--seconds", "30", "--out", str(taught)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("R^2 1.0000") == 3 and done.stdout.count("1.000f:") == 3, done.stdout
    again = load_experiment(str(taught), catalog())
    ctrl = CpgController(CpgWiring(again, catalog()[again.robot.name]), again.template().start)
    for frame in range(0, 120, 7):
        assert np.allclose(ctrl.act(frame, []), [motion[s][frame] for s in motion], atol=0.01)


def test_the_learnt_cpg_plays_faster_at_a_speed_factor():
    """Playback at speed 1.5 is the motion at 1.5 times the rate: at frame f the CPG is where it is
    at 1.5 f at speed 1 (every frequency scaled, the phases of the start kept)."""
    from dataclasses import replace

    import numpy as np

    from evofarm.common.cpg_controller import CpgController, CpgWiring
    from evofarm.common.experiment import load_experiment
    from evofarm.robots import catalog

    exp = load_experiment("nao-cpg", catalog())
    robot = catalog()["nao"]
    plain = CpgController(CpgWiring(exp, robot), np.zeros(0))
    fast = CpgController(CpgWiring(replace(exp, adaptive_cpg=replace(exp.adaptive_cpg, speed=1.5, fade_in_s=0.0)), robot),
                         np.zeros(0))
    unfaded = CpgController(CpgWiring(replace(exp, adaptive_cpg=replace(exp.adaptive_cpg, fade_in_s=0.0)), robot), np.zeros(0))
    for frame in (2, 10, 40, 100):
        assert np.allclose(fast.act(frame, []), unfaded.act(int(frame * 1.5), []), atol=1e-9)
    assert not np.allclose(plain.act(10, []), fast.act(10, []))


def test_learn_cpg_refuses_bad_input_in_one_line(tmp_path):
    """Another controller kind, a period left out by --skip, a missing trace: exit 2, one line
    naming what is wrong, no traceback."""
    import subprocess
    import sys
    from pathlib import Path

    import numpy as np

    from tests.trace_helpers import write_trace

    base = tmp_path / "cpg.toml"
    base.write_text('preset = "darwin-walk"\n[controller]\nkind = "adaptive-cpg"\ninputs = []\noutputs = ["LegUpperR"]\n')
    t = np.arange(0, 2, 0.032)
    trace = write_trace(tmp_path / "walk.csv", t, {"LegUpperR": 0.1 * np.sin(10 * t)})
    evofarm = str(Path(sys.executable).with_name("evofarm"))
    for args, needle in ((["--experiment", "darwin-walk"], "--experiment"), (["--experiment", str(base), "--skip", "1.8"], "--skip"),
                         (["--experiment", str(base)], "TRACE")):
        given = str(tmp_path / "none.csv") if needle == "TRACE" else str(trace)
        done = subprocess.run([evofarm, "learn-cpg", given, *args, "--period", "0.6", "--out", str(tmp_path / "o.toml")],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2 and done.stderr.count("\n") == 1 and needle in done.stderr, done.stderr

"""The fidelity gate (SPEC 4): on the shipped simulation defaults the DARwIn-OP walks with its
manufacturer's gait; with the settings before the gate it does not. A change of the model, the
servo or the solver that breaks these does not land."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.farm_helpers import free_port
from tests.gate import GATE, run

pytestmark = pytest.mark.sim

# The servo and holders before the gate (PyBullet's position motor at 62.5 rad/s per rad, the
# MX-28's no-load speed, rigid holders) and its solver, 3 sub-steps x 15 iterations.
BEFORE = {"servo_gain": 62.5, "servo_max_velocity": 5.76, "servo_acceleration": 0.0, "joint_damping": 0.0}


@pytest.mark.parametrize("trial", GATE, ids=[t.name for t in GATE])
def test_the_shipped_defaults_pass_the_gate(trial):
    result = run(trial)
    assert result["seconds"] == pytest.approx(20.48)
    assert result["passed"], result


@pytest.mark.parametrize("old", [BEFORE, {"substeps": 3, "solver_iterations": 15}, {"hold": "fixed"}],
                         ids=["servo", "solver", "rigid holders"])
def test_each_setting_before_the_gate_makes_the_gait_fail(old):
    """The stiff servo, the cheap solver and rigid holders each break walking by themselves (the
    holders: with E16's servos driven, the hip and ankle rolls become rigid)."""
    trial = GATE[2] if "hold" in old else GATE[1]
    assert not run(trial, old)["passed"]


def _evofarm(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("evofarm")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=240, cwd=cwd,
                          env=dict(os.environ), stdin=subprocess.DEVNULL)


@pytest.mark.farm
def test_darwin_walk_runs_and_its_replay_walks(tmp_path):
    """What a user does: `evofarm run darwin-walk --max-evaluations 1`, then `evofarm replay`."""
    done = _evofarm("run", "darwin-walk", "--max-evaluations", "1", "--workers", "1", "--no-dashboard",
                    "--listen", f"tcp/127.0.0.1:{free_port()}", "--run-dir", str(tmp_path / "walk"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr + done.stdout
    done = _evofarm("replay", str(tmp_path / "walk"), "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)
    assert got["reason"] == "time limit" and got["N"] == 640
    assert got["distance_m"] >= 1.5 and got["oscillating"] and got["locomotion"]
    assert got["fitness"] == got["stored_fitness"]

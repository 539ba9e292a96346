"""The pure core imports neither zenoh nor pybullet (SPEC 1)."""

import subprocess
import sys

PURE = [
    "evofarm.common.genome", "evofarm.common.ctrnn", "evofarm.common.mutation",
    "evofarm.common.experiment", "evofarm.common.robot_info", "evofarm.common.errors",
    "evofarm.server.population", "evofarm.server.selection", "evofarm.server.stop", "evofarm.robots",
]


def test_pure_modules_import_neither_zenoh_nor_pybullet():
    code = (
        "import sys, importlib\n"
        f"for m in {PURE!r}: importlib.import_module(m)\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('zenoh', 'pybullet', 'pybullet_data')]\n"
        "print(','.join(bad))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ""

"""The examples of examples/ run as their docstrings say: one evaluation with no network, and
a status watcher on a real farm. (The toy plug-in package is installed in tests/test_deploy.py.)"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from .farm_helpers import endpoint, free_port, server, workers

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def example(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(EXAMPLES / args[0]), *args[1:]], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def test_one_genome_is_evaluated_the_same_each_time_with_no_network():
    a, b = example("evaluate_one.py", "darwin-e16", "3"), example("evaluate_one.py", "darwin-e16", "3")
    assert a.returncode == 0 and a.stdout.startswith("fitness ") and "delta = " in a.stdout, a.stderr
    assert a.stdout == b.stdout
    assert example("evaluate_one.py", "darwin-e16", "4").stdout != a.stdout


def test_the_status_watcher_prints_a_live_farms_progress(procs, tmp_path):
    port = free_port()
    server(procs, tmp_path, "darwin-e16", "watched", port)
    workers(procs, tmp_path, port, 1)
    done = example("watch_status.py", endpoint(port), "watched", "4")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) >= 2 and all(line.startswith("watched: ") and "evaluations" in line for line in lines)

"""The walkers the docs show (docs/walkers/: a run's experiment, checkpoint and best) walk when
replayed by today's code: the stored fitness again, bit for bit, the whole 20 s upright, and at
least the distance docs/neural-walkers.md gives them."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from .farm_helpers import EVOFARM

WALKERS = Path(__file__).resolve().parents[1] / "docs" / "walkers"
# The distance each walker covers in the docs (m), rounded down.
DISTANCE_M = {"far-s3": 4.49, "far-s6": 6.67, "h0-s2": 4.26, "h2-s6": 5.11, "h3-s3": 5.40, "upright-far-s1": 2.91}


@pytest.mark.sim
@pytest.mark.parametrize("name", sorted(p.name for p in WALKERS.iterdir() if p.is_dir()))
def test_a_walker_in_the_docs_walks_when_replayed(name):
    done = subprocess.run([EVOFARM, "replay", str(WALKERS / name), "--json"], capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)
    assert got["fitness"] == got["stored_fitness"], "replayed bit for bit"
    assert got["reason"] == "time limit" and got["N"] == 640, "upright the whole 20 s"
    assert got["distance_m"] >= DISTANCE_M[name], got["distance_m"]

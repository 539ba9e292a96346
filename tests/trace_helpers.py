"""A recorded motion as a replay's --trace CSV would hold it, for the recording commands' tests."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np


def write_trace(path: Path, t: np.ndarray, motion: dict[str, np.ndarray]) -> Path:
    """Writes frames at times ``t`` with each servo's measured angle (rad in ``motion``, degrees
    in the file, as traces hold them)."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["frame", "time", *motion])
        for i, ti in enumerate(t):
            out.writerow([i, ti, *(math.degrees(motion[s][i]) for s in motion)])
    return path

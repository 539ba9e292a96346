"""Provides a gait analysis of a trace: does the network oscillate, and does the robot walk?

"Oscillating" (the seed's first sign of a gait, 3.6.1, 4.1.1): after the first second, some
driven leg servo keeps moving periodically: the autocorrelation of its angle has a peak of at
least 0.5 at a lag between 0.25 s and 2.5 s, with an amplitude (standard deviation) of at
least 2 degrees, over at least 5 s. "Locomotion": oscillating while the robot's position moves
at least 0.5 m from the start. And how much the path turns (`turning`), and how the feet
step (`steps`: lifts of one foot while the other carries the robot). Pure numpy over recorded
arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_PEAK = 0.5
MIN_AMPLITUDE_DEG = 2.0
MIN_DURATION_S = 5.0
LAGS_S = (0.25, 2.5)
MIN_DISTANCE_M = 0.5


@dataclass(frozen=True)
class Gait:
    oscillating: bool
    locomotion: bool
    period_s: float | None  # of the most periodic servo
    servo: str | None
    peak: float  # its autocorrelation peak
    amplitude_deg: float
    distance_m: float  # |p_N - p_0| on the ground plane
    duration_s: float
    turn_deg_per_m: float | None = None  # the path's curvature: heading change per metre walked


def turning(time_s: np.ndarray, xy: np.ndarray, window_s: float = 1.0) -> float | None:
    """The path's curvature after the first second, in degrees of heading per metre walked: the
    heading of each ``window_s`` of travel (a gait period's window takes its sway out),
    unwrapped, its change from first to last over the path's length; > 0 turns left. None on a
    path shorter than two windows or of less than 0.1 m."""
    dt = float(time_s[1] - time_s[0]) if len(time_s) > 1 else 1.0
    step = max(1, int(round(window_s / dt)))
    points = xy[int(round(1.0 / dt))::step]
    d = np.diff(points, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    if len(d) < 2 or seg.sum() < 0.1:
        return None
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    between = seg.sum() - 0.5 * (seg[0] + seg[-1])  # from the first window's middle to the last's
    return float(np.degrees(heading[-1] - heading[0]) / between)


def analyse(time_s: np.ndarray, xy: np.ndarray, angles_deg: dict[str, np.ndarray]) -> Gait:
    """Gait of one evaluation.

    Args:
        time_s: (N + 1,) frame times.
        xy: (N + 1, 2) positions on the ground plane.
        angles_deg: servo name -> (N + 1,) angles in degrees (the network-driven leg servos).
    """
    duration = float(time_s[-1] - time_s[0])
    distance = float(np.hypot(*(xy[-1] - xy[0])))
    dt = float(time_s[1] - time_s[0]) if len(time_s) > 1 else 1.0
    skip = int(round(1.0 / dt))
    best = (0.0, None, None, 0.0)  # peak, servo, period, amplitude
    if duration - 1.0 >= MIN_DURATION_S:
        lo, hi = int(LAGS_S[0] / dt), int(LAGS_S[1] / dt)
        for name, series in angles_deg.items():
            x = np.asarray(series[skip:], dtype=float)
            x = x - x.mean()
            amp = float(x.std())
            if amp < MIN_AMPLITUDE_DEG or len(x) <= hi + 1:
                continue
            ac = np.correlate(x, x, mode="full")[len(x) - 1 :]
            ac = ac / ac[0] / (1.0 - np.arange(len(x)) / len(x))  # unbiased, normalised
            seg = ac[lo : hi + 1]
            top = float(seg.max())
            # A periodic angle peaks again at every multiple of its period: the period is the
            # first peak nearly as high as the highest.
            inner = np.flatnonzero((seg[1:-1] >= seg[:-2]) & (seg[1:-1] >= seg[2:])) + 1
            near = inner[seg[inner] >= 0.9 * top]
            lag = lo + (int(near[0]) if len(near) else int(np.argmax(seg)))
            if top > best[0]:
                best = (top, name, lag * dt, amp)
    peak, servo, period, amp = best
    oscillating = peak >= MIN_PEAK
    return Gait(oscillating, oscillating and distance >= MIN_DISTANCE_M, period if oscillating else None,
                servo if oscillating else None, peak, amp, distance, duration,
                turning(time_s, xy, period if oscillating else 1.0))


MIN_LIFT_S = 0.1


def steps(touch: np.ndarray, frame_s: float, min_lift_s: float = MIN_LIFT_S) -> tuple[int, ...]:
    """Per foot, its steps: the times it leaves the ground for at least ``min_lift_s`` and comes
    back down while every other foot stays on the ground (a hop or a fall is no step).

    Args:
        touch: (N + 1, feet) contact per frame, 1 on the ground.
    """
    down = np.asarray(touch) > 0.5
    n_frames, feet = down.shape
    shortest = max(1, int(round(min_lift_s / frame_s)))
    counts = []
    for k in range(feet):
        up = np.flatnonzero(np.diff(down[:, k].astype(np.int8)) == -1) + 1  # first frame off the ground
        back = np.flatnonzero(np.diff(down[:, k].astype(np.int8)) == 1) + 1  # first frame down again
        others = np.delete(down, k, axis=1).all(axis=1)
        n = 0
        for start in up:
            later = back[back > start]
            if len(later) and later[0] - start >= shortest and others[start : later[0]].all():
                n += 1
        counts.append(n)
    return tuple(counts)

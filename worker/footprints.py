"""Provides seed 003's footprint graph: which foot touches the ground at each step of a replay,
with the metronome's strikes, for the training schedule and the test schedules."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from evofarm.common.metronome import SCHEDULES, schedule_of

from .evaluation import Evaluator


def write_footprints(exp, values: np.ndarray, out_dir: Path, prefix: str = "footprints") -> list[Path]:
    """One PNG per schedule (``<prefix>-<schedule>.png``): the individual replayed on each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name in SCHEDULES:
        e = replace(exp, metronome=replace(exp.metronome, schedule=name))
        schedule = schedule_of(e)
        e = replace(e, simulation=replace(e.simulation, frames=schedule.steps))
        ev = Evaluator(e)
        try:
            result = ev.evaluate(values, trace=True)
        finally:
            ev.close()
        tr = result.traces[0]
        legs = [c for c in tr.columns if c.startswith("touch_")]
        touch = np.column_stack([tr.column(c) for c in legs]) > 0.5
        fig, ax = plt.subplots(figsize=(12, 0.5 * len(legs) + 1.6))
        ax.imshow(touch.T, aspect="auto", cmap="Greys", interpolation="nearest", extent=(0, len(touch), len(legs) - 0.5, -0.5))
        for s in schedule.strikes():
            ax.axvline(s, color="tab:red", lw=0.6, alpha=0.8)
        for c in schedule.conditions:
            label = "silence" if c.silent else f"{1 / (c.period * e.simulation.frame_s):.2f} Hz"
            ax.text(c.start + 2, 1.01, label, fontsize=8, va="bottom", transform=ax.get_xaxis_transform())
        ax.set_yticks(range(len(legs)), [c.removeprefix("touch_") + (" (tracked)" if k == 0 else "") for k, c in enumerate(legs)])
        ax.set_xlabel(f"step ({e.simulation.frame_s * 1000:g} ms); red: metronome strikes")
        ax.set_title(f"{name}: {result.components[0].text()}", fontsize=9, pad=16)
        fig.tight_layout()
        path = out_dir / f"{prefix}-{name}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written

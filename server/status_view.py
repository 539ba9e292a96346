"""Provides the farm's state as one dict: the fields `evofarm status --json` prints (SPEC 8) and
the dashboards' feed shows (SPEC 7), read from the scheduler and its strategy."""

from __future__ import annotations

import itertools
from typing import Any

import msgpack

from evofarm.common.wire import STATUS_WORKERS

from .scheduler import Scheduler
from .selection import Strategy

STATUS_DETAILS_BYTES = 256 * 1024  # the cells' details a status carries at most (the rest: None)
HISTORY_POINTS = 400  # points of the progress curve the status carries (evenly thinned)


def cell_states(s: Strategy) -> list[str]:
    """Each cell's state, row-major: "pending", "out" (handed out), "done" or "failed"."""
    waiting, out = set(s.line.waiting), s.line.out
    return ["failed" if c.failed else "done" if c.fitness is not None else
            "out" if c.id in out else "pending" if c.id in waiting else "done" for c in s.cells()]


def fitness_grid(s: Strategy) -> list[list[float | None]]:
    """Rows of fitness (None where not evaluated or failed)."""
    cells = s.cells()
    return [[c.fitness for c in cells[r * s.cols : (r + 1) * s.cols]] for r in range(s.rows)]


def farm_status(scheduler: Scheduler, now: float, farm: str, experiment: str, events_after: int = 0,
                workers_from: int = 0) -> dict[str, Any]:
    """The farm's state: the fields `evofarm status --json` prints (SPEC 8) and the
    dashboard's feed shows (SPEC 7). Events are those numbered above ``events_after``;
    workers are a page of `STATUS_WORKERS` from ``workers_from`` (of ``workers_total``)."""
    s = scheduler.strategy
    best = s.best
    leased = {lease.individual for lease in scheduler.leases.values()}
    states = cell_states(s)
    cells = []
    budget = STATUS_DETAILS_BYTES  # however many cells, their details stay within the wire cap
    for ind, state in zip(s.cells(), states):
        if state == "out":
            state = "evaluating" if ind.id in leased else "pending"
        size = len(msgpack.packb(ind.details, use_bin_type=True)) if ind.details else 0
        budget -= size
        cell = {"id": ind.id, "state": state, "fitness": ind.fitness, "parents": list(ind.parents),
                "born": ind.born, "details": ind.details if budget >= 0 else None}
        view = s.view_fields(ind)
        if view:
            cell["view"] = view
        cells.append(cell)
    stride = max(1, -(-len(scheduler.history) // HISTORY_POINTS))
    history = scheduler.history[::-1][::stride][::-1]  # thinned, always ending at the latest row
    st = scheduler.stop
    out = {
        "farm": farm,
        "experiment": experiment,
        "evaluations": s.evaluations,
        "tournaments": s.steps,  # the strategy's steps: tournaments of the grid (see "unit")
        "unit": s.unit,
        "pending": len(s.line.waiting),
        "in_flight": len(scheduler.leases),
        "paused": scheduler.paused,
        "drained": sorted(scheduler.drained),
        "finished": scheduler.finished,
        "elapsed_s": round(scheduler.elapsed(now), 3),
        "stop": {"tournaments": st.tournaments, "evaluations": st.evaluations,
                 "wall_time_s": st.wall_time_s, "fitness": st.fitness},
        "workers": [
            {
                "id": w.id, "host": w.host, "state": w.state,
                "last_pong_s": None if w.last_pong is None else round(now - w.last_pong, 3),
                "evaluations": w.evaluations, "task_id": w.task_id, "frame": w.frame,
                "mean_eval_s": None if w.mean_eval_s is None else round(w.mean_eval_s, 4),
            }
            for w in itertools.islice(scheduler.workers.values(), workers_from, workers_from + STATUS_WORKERS)
        ],
        "workers_from": workers_from,
        "workers_total": len(scheduler.workers),
        "best": None if best is None else {"id": best.id, "fitness": best.fitness},
        "grid": fitness_grid(s),
        "rows": s.rows,
        "cols": s.cols,
        "layout": s.layout,
        "cells": cells,
        "last_window": None if scheduler.last_window is None else list(scheduler.last_window),
        "history": [[r.steps, r.evaluations, r.max_fitness, r.mean_fitness] for r in history],
        "events": [[n, round(t, 3), text] for n, t, text in scheduler.recent_events if n > events_after],
        "event_count": scheduler.event_count,
        "counters": dict(scheduler.counters),
        "audit": {"on": scheduler.audit, "held": len(scheduler.held_audits), "untrusted": sorted(scheduler.untrusted)[:100]},
    }
    archive = getattr(s, "archive_view", None)  # a strategy with an archive of elites (map-elites)
    if archive is not None:
        out["archive"] = archive()
    return out

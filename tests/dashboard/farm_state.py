"""A farm state made by the real scheduler and strategy (no network), for dashboard tests,
snapshots and the dashboard benchmark: a 7x8 grid some tournaments in, with workers."""

from __future__ import annotations

import numpy as np

from evofarm.common.genome import GenomeTemplate
from evofarm.common.wire import pong_proof
from evofarm.common.mutation import ConservativeGaussMutator
from evofarm.server.leases import Task
from evofarm.server.scheduler import Scheduler
from evofarm.server.status_view import farm_status
from evofarm.server.selection import GridTournament
from evofarm.server.stop import StopCondition


def farm_state(workers: int = 6, results: int = 400, hosts: int = 3, seed: int = 1, strategy=GridTournament) -> dict:
    """The status dict of a run after ``results`` results from ``workers`` workers; times fixed."""
    t = GenomeTemplate(np.full(6, -1.0), np.full(6, 1.0), np.ones(6, bool), "t")
    s = Scheduler(strategy(t, ConservativeGaussMutator(), 7, 8, np.random.default_rng(seed)),
                  StopCondition(tournaments=3000), started=0.0)
    now = 0.0
    names = [(f"lab{w % hosts:02d}-{w:03d}", f"lab{w % hosts:02d}") for w in range(workers)]
    for worker, _ in names:
        s.register(worker, now)
    for k in range(results):
        worker, host = names[k % workers]
        now += 0.05
        task = s.request(worker, host, now)
        if not isinstance(task, Task):
            continue
        fitness = float(-np.sum((task.genome.values - 0.5) ** 2) + 5.0)
        v = task.genome.values
        s.report({"worker": worker, "host": host, "task_id": task.task_id, "lease": task.token,
                  "outcome": "result", "fitness": fitness, "eval_s": 0.37,
                  "components": {"alpha": 0.5, "beta": 0.25, "termination": "time", "N": 640,
                                 "descriptors": [float((v[0] + 1) / 2), float((v[1] + 1) / 2)]}}, now)
        s.seen(worker, host, now).last_pong = now  # it answered a ping (holding nothing now)
    for worker, host in names[: workers // 2]:  # half of them busy
        task = s.request(worker, host, now)
        if isinstance(task, Task):
            s.pong(worker, host, task.task_id, 412, now, pong_proof(task.token))
    s.workers[names[-1][0]].state = "lost"
    s.drained.add(names[0][1])
    s.event(now, f"machine {names[0][1]} drained: its workers get no new tasks")
    status = farm_status(s, now + 1.0, "demo-farm", "darwin-e16")
    for i, e in enumerate(status["events"]):  # wall times fixed: snapshots must not move
        e[1] = 1_800_000_000.0 + i
    return status

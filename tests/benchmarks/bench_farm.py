"""Benchmarks of the farm (SPEC 10), measured side by side in one run.

  efficiency  real DARwIn-OP evaluations: the farm with N local workers against N independent
              in-process evolution loops (the ideal) and against a concurrent.futures process
              pool evaluating generation by generation (what a user would write instead)
  synthetic   10 ms and no-op evaluations through the real server and Zenoh: efficiency and
              task round trips per second
  capacity    hundreds of simulated workers whose evaluation returns at once: round trips per
              second and dispatch latency (median, p99)

Run: .venv/bin/python -m tests.benchmarks.bench_farm efficiency|synthetic|capacity [options]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import multiprocessing as mp
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

EVOFARM = str(Path(sys.executable).with_name("evofarm"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ---- the ideal and the pool ---------------------------------------------------------------------


def _load(spec: str):
    from evofarm.common.experiment import load_experiment
    from evofarm.robots import catalog

    return load_experiment(spec, catalog())


def _strategy(exp, seed: int):
    from evofarm.server.runner import mutator_of
    from evofarm.server.selection import GridTournament

    e = exp.evolution
    return GridTournament(exp.template(), mutator_of(exp), e.rows, e.cols, np.random.default_rng(seed))


def _loop(spec: str, seed: int, evaluations: int) -> float:
    """One in-process evolution loop: ask, evaluate, tell. Returns its wall time."""
    from evofarm.worker.evaluation import Evaluator

    exp = _load(spec)
    ev, strategy = Evaluator(exp), _strategy(exp, seed)
    t0 = time.perf_counter()
    for _ in range(evaluations):
        ind = strategy.ask()
        strategy.tell(ind.id, ev.evaluate(ind.genome.values).fitness)
    return time.perf_counter() - t0


_POOL_EV = {}


def _pool_eval(args):
    spec, values = args
    ev = _POOL_EV.get(spec)
    if ev is None:
        from evofarm.worker.evaluation import Evaluator

        ev = _POOL_EV[spec] = Evaluator(_load(spec))
    return ev.evaluate(values).fitness


def ideal(spec: str, n: int, evaluations: int) -> float:
    """Evaluations per second of n independent loops, each the first `evaluations` of its own
    population (the same phase of evolution the farm and the pool are measured in)."""
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(n, mp_context=ctx) as pool:
        list(pool.map(_loop, [spec] * n, [0] * n, [1] * n))  # warm up: import, load the robot
        t0 = time.perf_counter()
        list(pool.map(_loop, [spec] * n, [1] * n, [evaluations] * n))  # seed 1, as the farm and the pool
        wall = time.perf_counter() - t0
    return evaluations * n / wall


def generational(spec: str, n: int, evaluations: int) -> float:
    """Evaluations per second of a process pool that evaluates every pending individual, then tells."""
    exp = _load(spec)
    strategy = _strategy(exp, 1)
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(n, mp_context=ctx) as pool:
        list(pool.map(_pool_eval, [(spec, exp.template().random(np.random.default_rng(0)).values)] * n * 2))
        done, t0 = 0, time.perf_counter()
        while done < evaluations:
            batch = [strategy.ask() for _ in range(strategy.pending)]
            results = list(pool.map(_pool_eval, [(spec, ind.genome.values) for ind in batch]))
            for ind, fitness in zip(batch, results):
                strategy.tell(ind.id, fitness)
            done += len(batch)
        wall = time.perf_counter() - t0
    return done / wall


# ---- the farm -------------------------------------------------------------------------------------


def _status(session, farm: str):
    from evofarm.common import wire

    for reply in session.get(f"evofarm/{farm}/status", payload=wire.encode("get_status"), timeout=3.0):
        if reply.ok is not None:
            return wire.decode(reply.ok.payload.to_bytes(), "status")["status"]
    return None


def _probe(port: int):
    from evofarm.zenoh_session import make_config

    import zenoh

    return zenoh.open(make_config("client", [f"tcp/127.0.0.1:{port}"]))


def farm_rate(spec: str, n: int, evaluations: int, worker_cmd: list[str] | None = None,
              warmup: int | None = None) -> dict:
    """Evaluations per second through `evofarm server` + N worker processes, from status samples."""
    port = free_port()
    tmp = Path(tempfile.mkdtemp(prefix="bench-farm-"))
    warmup = warmup if warmup is not None else max(n * 4, evaluations // 10)
    server = subprocess.Popen(
        [EVOFARM, "server", spec, "--listen", f"tcp/127.0.0.1:{port}", "--run-dir", str(tmp / "run"),
         "--farm", "bench", "--seed", "1", "--max-evaluations", str(evaluations + warmup + n * 4)],
        stdout=subprocess.DEVNULL, stderr=open(tmp / "server.err", "w"), start_new_session=True)
    cmd = worker_cmd or [EVOFARM, "worker", "--procs", str(n)]
    workers = subprocess.Popen(cmd + ["--connect", f"tcp/127.0.0.1:{port}", "--farm", "bench"],
                               stdout=subprocess.DEVNULL, stderr=open(tmp / "workers.err", "w"), start_new_session=True)
    session = _probe(port)
    try:
        def wait_for(count):
            while True:
                s = _status(session, "bench")
                if s is not None and s["evaluations"] >= count:
                    return time.perf_counter(), s["evaluations"]
                time.sleep(0.5)  # a status costs the server a little: do not measure our own polling
        t1, e1 = wait_for(warmup)
        t2, e2 = wait_for(warmup + evaluations)
        return {"rate": (e2 - e1) / (t2 - t1)}
    finally:
        session.close()
        for p in (workers, server):
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for p in (workers, server):
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        shutil.rmtree(tmp, ignore_errors=True)


def cmd_efficiency(args) -> None:
    for spec in args.experiments:
        ideal_rate = ideal(spec, args.workers, args.evaluations)
        farm = farm_rate(spec, args.workers, args.evaluations, warmup=args.workers * 2)["rate"]
        pool = generational(spec, args.workers, args.evaluations)
        print(json.dumps({
            "experiment": spec, "workers": args.workers, "evaluations": args.evaluations,
            "ideal_per_s": round(ideal_rate, 2), "farm_per_s": round(farm, 2), "pool_per_s": round(pool, 2),
            "farm_over_ideal": round(farm / ideal_rate, 3), "farm_over_pool": round(farm / pool, 3),
        }), flush=True)


# ---- synthetic evaluations ---------------------------------------------------------------------------


def synthetic_worker_main(argv=None) -> int:
    """A worker process whose evaluation is a busy loop of --eval-ms (0: returns at once)."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", action="append")
    parser.add_argument("--farm")
    parser.add_argument("--eval-ms", type=float, default=0.0)
    parser.add_argument("--id", default="syn")
    args = parser.parse_args(argv)
    from evofarm.worker import client as client_mod
    from evofarm.zenoh_session import make_config, open_session

    class Synthetic(client_mod.Worker):
        def _evaluator(self, exp):
            return self

        def evaluate(self, values, progress=None, **kw):
            end = time.perf_counter() + args.eval_ms / 1000.0
            while time.perf_counter() < end:
                pass
            return _Result(float(np.sum(values)))

    session = open_session(make_config("client", args.connect), "worker")
    w = Synthetic(session, f"{args.id}-{os.getpid()}", args.farm)
    signal.signal(signal.SIGTERM, lambda *a: setattr(w, "stopping", True))
    try:
        w.run()
    finally:
        w.close()
        session.close()
    return 0


class _Result:
    def __init__(self, fitness):
        self.fitness = fitness

    def to_dict(self):
        return {"fitness": self.fitness}


def _synthetic_fleet_cmd(n: int, eval_ms: float) -> list[str]:
    """A shell command that runs n synthetic workers (so the farm harness can start and stop it)."""
    one = f"{sys.executable} -m tests.benchmarks.bench_farm synthetic-worker --eval-ms {eval_ms}"
    return ["bash", "-c", f'trap "kill 0" TERM; for i in $(seq {n}); do {one} "$@" & done; wait', "fleet"]


def _busy_loop(eval_ms: float, seconds: float) -> int:
    count, end = 0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        stop = time.perf_counter() + eval_ms / 1000.0
        while time.perf_counter() < stop:
            pass
        count += 1
    return count


def _synthetic_ideal(n: int, eval_ms: float, seconds: float = 5.0) -> float:
    with cf.ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as pool:
        return sum(pool.map(_busy_loop, [eval_ms] * n, [seconds] * n)) / seconds


def cmd_synthetic(args) -> None:
    ideal10 = _synthetic_ideal(args.workers, 10.0)
    farm10 = farm_rate("darwin-e16", args.workers, 1000, _synthetic_fleet_cmd(args.workers, 10.0))["rate"]
    noop = farm_rate("darwin-e16", args.workers, 20000, _synthetic_fleet_cmd(args.workers, 0.0), warmup=2000)["rate"]
    print(json.dumps({"workers": args.workers, "ideal_10ms_per_s": round(ideal10, 1), "farm_10ms_per_s": round(farm10, 1),
                      "efficiency_10ms": round(farm10 / ideal10, 3), "noop_round_trips_per_s": round(noop, 1)}))


# ---- capacity ----------------------------------------------------------------------------------------


def _capacity_process(port: int, farm: str, n: int, seconds: float, out) -> None:
    """n simulated workers (threads) sharing one session: request, return at once, report."""
    from evofarm.common import wire

    session = _probe(port)
    latencies: list[float] = []
    counts = [0] * n
    stop_at = time.perf_counter() + seconds

    def one(i):
        wid = f"cap-{os.getpid()}-{i}"
        ask = wire.encode("get_task", worker=wid, host="bench", wait_s=1.0)
        task = None
        while time.perf_counter() < stop_at:
            t0 = time.perf_counter()
            if task is None:
                msg = _ask(session, f"evofarm/{farm}/task", ask)
                if msg is None or msg["type"] != "task":
                    continue
                task = msg
            report = wire.encode("report", worker=wid, host="bench", task_id=task["task_id"], lease=task["lease"],
                                 outcome="result", fitness=1.0, next=True)
            # Dispatch latency: report sent -> next task received (the first of the report's two replies).
            task = _first_task(session, f"evofarm/{farm}/result", report)
            latencies.append(time.perf_counter() - t0)
            counts[i] += 1

    threads = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    session.close()
    out.put((sum(counts), latencies))


def _first_task(session, key, payload):
    import zenoh

    from evofarm.common import wire

    got, done = {}, threading.Event()

    def on_reply(reply):
        if reply.ok is not None:
            msg = wire.decode(reply.ok.payload.to_bytes())
            if msg["type"] == "task" and "task" not in got:
                got["task"] = msg
                done.set()

    session.get(key, zenoh.handlers.Callback(on_reply, done.set), payload=payload, timeout=5.0,
                consolidation=zenoh.ConsolidationMode.NONE)
    done.wait(6.0)
    return got.get("task")


def _ask(session, key, payload):
    from evofarm.common import wire

    for reply in session.get(key, payload=payload, timeout=5.0):
        if reply.ok is not None:
            return wire.decode(reply.ok.payload.to_bytes())
    return None


def cmd_capacity(args) -> None:
    port = free_port()
    tmp = Path(tempfile.mkdtemp(prefix="bench-cap-"))
    server = subprocess.Popen(
        [EVOFARM, "server", args.experiment, "--listen", f"tcp/127.0.0.1:{port}", "--run-dir", str(tmp / "run"),
         "--farm", "cap", "--seed", "1"], stdout=subprocess.DEVNULL, stderr=open(tmp / "server.err", "w"),
        start_new_session=True)
    time.sleep(2.0)
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    per = args.workers // args.processes
    procs = [ctx.Process(target=_capacity_process, args=(port, "cap", per, args.seconds, out))
             for _ in range(args.processes)]
    try:
        for p in procs:
            p.start()
        results = [out.get(timeout=args.seconds + 60) for _ in procs]
        for p in procs:
            p.join(30)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(20)
        shutil.rmtree(tmp, ignore_errors=True)
    total = sum(r[0] for r in results)
    lat = sorted(x for r in results for x in r[1])
    print(json.dumps({
        "simulated_workers": per * args.processes, "seconds": args.seconds, "round_trips_per_s": round(total / args.seconds, 1),
        "dispatch_latency_median_ms": round(1000 * statistics.median(lat), 2),
        "dispatch_latency_p99_ms": round(1000 * lat[int(0.99 * (len(lat) - 1))], 2),
    }))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("efficiency")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--evaluations", type=int, default=600)
    p.add_argument("--experiments", nargs="+", default=["darwin-e16"])
    p.set_defaults(func=cmd_efficiency)
    p = sub.add_parser("synthetic")
    p.add_argument("--workers", type=int, default=2)
    p.set_defaults(func=cmd_synthetic)
    p = sub.add_parser("capacity")
    p.add_argument("--workers", type=int, default=500)
    p.add_argument("--processes", type=int, default=4)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--experiment", default=str(Path(__file__).with_name("capacity.toml")))
    p.set_defaults(func=cmd_capacity)
    p = sub.add_parser("synthetic-worker")
    p.set_defaults(func=None)
    args, rest = parser.parse_known_args(argv)
    if args.cmd == "synthetic-worker":
        sys.exit(synthetic_worker_main(rest))
    args.func(args)


if __name__ == "__main__":
    main()

"""Benchmarks of the farm (SPEC 10), measured side by side in one run.

  efficiency  real DARwIn-OP evaluations, in rounds: the farm with N local workers, and the
              very genomes it evaluated (read from its journal) evaluated by N in-process loops
              (the limit) and by a concurrent.futures process pool, generation by generation of
              grid-size batches (what a user would write instead); the order alternates between
              rounds; median ratio over rounds
  interleaved the farm and the limit in short alternating segments (the farm paused while the
              limit runs): the same comparison with this machine's drift cancelled
  synthetic   10 ms and no-op evaluations through the real server and Zenoh: efficiency and
              task round trips per second (no-op: against a process pool's in the same round)
  capacity    hundreds of simulated workers whose evaluation returns at once (or waits a given
              time): round trips per second and dispatch latency (median, p99)
  cost        where the CPU goes: CPU time per result of the server's and one worker's
              threads (from /proc), with no-op or N ms evaluations
  generations what waiting for generations can cost at most: the last evaluations of a run
              directory timed one by one, then the schedule of N workers taking the next one
              when free (the limit) against generations of grid size (the pool), no noise
  checkpoint  what writing a run's checkpoint costs the server's thread: its JSON encoding and
              compression, genome values as text (now) and as floats (before), and the whole write
  pings       what pinging N workers costs per ping: reply channels (now) against callbacks
  serverloop  the server's own work per result, without Zenoh or other processes: two simulated
              no-op workers' reports handed straight to the server's handler in one process
              (time per result; under callgrind, instructions per result: see docs/benchmarks.md)
  busy        whether a farm's workers wait: each worker's evaluations and mean evaluation time
              over a window (from status), the share of the wall time they spent evaluating

Run: .venv/bin/python -m tests.benchmarks.bench_farm efficiency|interleaved|synthetic|capacity|cost|generations|checkpoint|pings|serverloop|busy [options]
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
import time
from pathlib import Path

import numpy as np

EVOFARM = str(Path(sys.executable).with_name("evofarm"))


class Steal:
    """The share of CPU time the hypervisor gave to others while a benchmark ran (the "steal"
    column of /proc/stat): this VM's speed swings with it, so benchmarks print it alongside."""

    def __init__(self):
        self.start = self._read()

    @staticmethod
    def _read() -> tuple[int, int]:
        try:
            fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        except (OSError, ValueError):
            return 0, 0
        return fields[7] if len(fields) > 7 else 0, sum(fields[:8])

    def share(self) -> float | None:
        (s0, t0), (s1, t1) = self.start, self._read()
        return round((s1 - s0) / (t1 - t0), 3) if t1 > t0 else None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ---- the ideal and the pool ---------------------------------------------------------------------


def _load(spec: str):
    from evofarm.common.experiment import load_experiment
    from evofarm.robots import catalog

    return load_experiment(spec, catalog())


_POOL_EV = {}


def _pool_eval(args):
    spec, values = args
    ev = _POOL_EV.get(spec)
    if ev is None:
        from evofarm.worker.evaluation import Evaluator

        ev = _POOL_EV[spec] = Evaluator(_load(spec))
    return ev.evaluate(values).fitness


# ---- the farm -------------------------------------------------------------------------------------


def _status(session, farm: str):
    from evofarm.common import wire

    for reply in session.get(f"evofarm/{farm}/status", payload=wire.encode("get_status"), timeout=3.0):
        if reply.ok is not None:
            return wire.decode(reply.ok.payload.to_bytes(), "status")["status"]
    return None


def _probe(port: int):
    from evofarm.net.session import make_config

    import zenoh

    return zenoh.open(make_config("client", [f"tcp/127.0.0.1:{port}"]))


def farm_rate(spec: str, n: int, evaluations: int, worker_cmd: list[str] | None = None,
              warmup: int | None = None, keep: Path | None = None, observers: list[list[str]] = ()) -> dict:
    """Evaluations per second through `evofarm server` + N worker processes, from status samples.

    With ``keep``, the run directory is left there (to read what was evaluated). ``observers``
    are more commands (given ``--connect EP --farm bench``) that run meanwhile: dashboards."""
    port = free_port()
    tmp = Path(tempfile.mkdtemp(prefix="bench-farm-")) if keep is None else keep
    warmup = warmup if warmup is not None else max(n * 4, evaluations // 10)
    # The run's stop condition lies well past the window, which ends with the farm still at work:
    # a finished server answers status for its grace second with the count stopped, and a window
    # ended by the first sample after the finish (samples are 0.5 s apart) ran up to 0.5 s long.
    # With the stop a few results past the window, as it was, that read 10 ms efficiency ~4 %
    # low on average, and no-op rates ~6 % low (measured side by side: docs/benchmarks.md).
    server = subprocess.Popen(
        [EVOFARM, "server", spec, "--listen", f"tcp/127.0.0.1:{port}", "--run-dir", str(tmp / "run"),
         "--farm", "bench", "--seed", "1", "--max-evaluations", str(2 * (evaluations + warmup) + n * 4)],
        stdout=subprocess.DEVNULL, stderr=open(tmp / "server.err", "w"), start_new_session=True)
    cmd = worker_cmd or [EVOFARM, "worker", "--procs", str(n)]
    workers = subprocess.Popen(cmd + ["--connect", f"tcp/127.0.0.1:{port}", "--farm", "bench"],
                               stdout=subprocess.DEVNULL, stderr=open(tmp / "workers.err", "w"), start_new_session=True)
    watchers = [subprocess.Popen(cmd + ["--connect", f"tcp/127.0.0.1:{port}", "--farm", "bench"],
                                 stdout=subprocess.DEVNULL, stderr=open(tmp / f"observer{i}.err", "w"),
                                 start_new_session=True) for i, cmd in enumerate(observers)]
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
        return {"rate": (e2 - e1) / (t2 - t1), "window": (e1, e2), "run_dir": tmp / "run"}
    finally:
        session.close()
        stop_all((*watchers, workers, server), tmp if keep is None else None)


def stop_all(procs, tmp: Path | None = None) -> None:
    """SIGTERM to each process group (they hand work back and close), SIGKILL after 20 s; then
    removes ``tmp``."""
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    for p in procs:
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)


def evaluated_genomes(run_dir: Path, window: tuple[int, int]) -> list[list[float]]:
    """The genomes a farm run evaluated, in the order its results were applied, within a window."""
    from evofarm.common.genome import unpack_values
    from evofarm.server import journal
    from evofarm.server.runner import fresh_strategy, load_run_experiment
    from evofarm.server.run_store import RunStore

    exp = load_run_experiment(RunStore(run_dir))
    genomes = {c.id: c.genome.values.tolist() for c in fresh_strategy(exp).cells() if c is not None}
    order = []
    for rec in journal.read(run_dir / "journal.bin").records:
        if "offspring" in rec:  # a step of any strategy (a tournament, a map-elites insertion, ...)
            genomes.update({o[0]: unpack_values(o[3]).tolist() for o in rec["offspring"]})
        elif rec.get("k") == "result":
            order.append(rec["i"])
    return [genomes[i] for i in order[window[0] : window[1]]]


def ideal_on(spec: str, n: int, genomes) -> float:
    """The limit: n processes evaluating the same genomes the farm did, each taking the next one
    as soon as it is free (no network, no generations, perfect balance)."""
    return _fresh_pool_rate(spec, n, genomes)


def pool_on(spec: str, n: int, genomes, generation: int) -> float:
    """A process pool evaluating the same genomes generation by generation (waits for each)."""
    return _fresh_pool_rate(spec, n, genomes, generation)


def _fresh_pool_rate(spec: str, n: int, genomes, generation: int | None = None) -> float:
    with cf.ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as pool:
        list(pool.map(_pool_eval, [(spec, np.asarray(genomes[0]))] * n * 2))  # warm up
        return _limit_rate(pool, spec, genomes, generation)


def cmd_efficiency(args) -> None:
    """Rounds of farm, limit and pool back to back: each ratio compares runs minutes apart at
    most (this machine's speed drifts over minutes). The order alternates: odd rounds run the
    farm first and the limit and pool on the genomes it evaluated, even rounds run the limit and
    pool first, on the previous round's genomes (the farm, seeded alike, evaluates much the same
    ones), then the farm; a drift within rounds then weighs on both sides. The median over
    rounds is reported, also per order, with every round's numbers."""
    for spec in args.experiments:
        exp = _load(spec)
        size = exp.evolution.rows * exp.evolution.cols
        rounds, previous, steal = [], None, Steal()

        def farm():
            keep = Path(tempfile.mkdtemp(prefix="bench-eff-"))
            try:
                got = farm_rate(spec, args.workers, args.evaluations, warmup=args.workers * 2, keep=keep)
                return got["rate"], evaluated_genomes(got["run_dir"], got["window"])
            finally:
                shutil.rmtree(keep, ignore_errors=True)

        for k in range(args.rounds):
            if k % 2 == 1:
                ideal_rate, pool = ideal_on(spec, args.workers, previous), pool_on(spec, args.workers, previous, size)
                rate, previous = farm()
            else:
                rate, previous = farm()
                ideal_rate, pool = ideal_on(spec, args.workers, previous), pool_on(spec, args.workers, previous, size)
            rounds.append({"farm": rate, "ideal": ideal_rate, "pool": pool, "farm_first": k % 2 == 0})

        def summary(rs):
            over_ideal = sorted(r["farm"] / r["ideal"] for r in rs)
            over_pool = sorted(r["farm"] / r["pool"] for r in rs)
            return {"farm_over_ideal_median": round(statistics.median(over_ideal), 3),
                    "farm_over_ideal_range": [round(over_ideal[0], 3), round(over_ideal[-1], 3)],
                    "farm_over_pool_median": round(statistics.median(over_pool), 3),
                    "farm_over_pool_range": [round(over_pool[0], 3), round(over_pool[-1], 3)]}

        by_order = {name: summary([r for r in rounds if r["farm_first"] == first])
                    for name, first in (("farm_first", True), ("farm_last", False))
                    if any(r["farm_first"] == first for r in rounds)}
        print(json.dumps({
            "experiment": spec, "workers": args.workers, "evaluations": args.evaluations,
            "rounds": [{k: (round(v, 2) if isinstance(v, float) else v) for k, v in r.items()} for r in rounds],
            **summary(rounds), "by_order": by_order, "cpu_steal_share": steal.share(),
        }), flush=True)


def _control(session, farm: str, token: str, action: str) -> None:
    from evofarm.common import wire

    payload = wire.encode("control", action=action, token=token)
    replies = [wire.decode(r.ok.payload.to_bytes()) for r in session.get(f"evofarm/{farm}/control", payload=payload,
                                                                          timeout=5.0) if r.ok is not None]
    if not replies or replies[0]["type"] != "control_ok":
        raise RuntimeError(f"control {action} failed: {replies}")


def _limit_rate(pool, spec: str, genomes, generation: int | None = None) -> float:
    """Genomes per second through ``pool``: all at once (the limit), or generation by generation."""
    step = generation or len(genomes)
    t0 = time.perf_counter()
    for k in range(0, len(genomes), step):
        list(pool.map(_pool_eval, [(spec, np.asarray(g)) for g in genomes[k : k + step]]))
    return len(genomes) / (time.perf_counter() - t0)


def cmd_interleaved(args) -> None:
    """The farm and the limit in short alternating segments, so that this machine's drift over
    minutes weighs on both alike. One farm (server + N workers) and one pool of N processes
    (the limit: each takes the next genome as soon as it is free) live through the whole run;
    while one side runs the other waits, its processes idle (the farm paused with a control
    message: its workers finish what they hold, then long-poll). Each farm segment's
    evaluations are timed from status samples; the limit then evaluates exactly those genomes
    (read from the journal), and the same pool generation by generation (grid-size batches: the
    generational pool). The order within a pair alternates (limit and pool first: the previous
    farm segment's genomes). Reported: the ratios of the totals, and the median and range of
    the per-pair ratios."""
    from evofarm.server.run_store import RunStore

    port, tmp = free_port(), Path(tempfile.mkdtemp(prefix="bench-inter-"))
    run_dir = tmp / "run"
    server = subprocess.Popen(
        [EVOFARM, "server", args.experiment, "--listen", f"tcp/127.0.0.1:{port}", "--run-dir", str(run_dir),
         "--farm", "bench", "--seed", "1"], stdout=subprocess.DEVNULL, stderr=open(tmp / "server.err", "w"),
        start_new_session=True)
    workers = subprocess.Popen([EVOFARM, "worker", "--procs", str(args.workers), "--connect", f"tcp/127.0.0.1:{port}",
                                "--farm", "bench"], stdout=subprocess.DEVNULL, stderr=open(tmp / "workers.err", "w"),
                               start_new_session=True)
    session = _probe(port)
    pool = cf.ProcessPoolExecutor(args.workers, mp_context=mp.get_context("spawn"))
    steal = Steal()
    try:
        while _status(session, "bench") is None:
            time.sleep(0.2)
        token = RunStore(run_dir).control_token()

        def farm_segment():
            _control(session, "bench", token, "resume")
            st = _status(session, "bench")
            while st["evaluations"] < st_before["evaluations"] + 2 * args.workers:  # every worker busy again
                time.sleep(0.05)
                st = _status(session, "bench")
            t0, e0 = time.perf_counter(), st["evaluations"]
            time.sleep(args.seconds)
            st = _status(session, "bench")
            t1, e1 = time.perf_counter(), st["evaluations"]
            _control(session, "bench", token, "pause")
            while _status(session, "bench")["in_flight"]:  # the held tasks finish
                time.sleep(0.05)
            return (e1 - e0) / (t1 - t0), evaluated_genomes(run_dir, (e0, e1))

        st_before = _status(session, "bench")
        _, genomes = farm_segment()  # warm-up: workers registered, evaluators made
        list(pool.map(_pool_eval, [(args.experiment, np.asarray(genomes[0]))] * args.workers * 2))
        exp = _load(args.experiment)
        size = exp.evolution.rows * exp.evolution.cols
        pairs = []
        for k in range(args.pairs):
            st_before = _status(session, "bench")
            if k % 2:
                limit = _limit_rate(pool, args.experiment, genomes)
                generational = _limit_rate(pool, args.experiment, genomes, size)
                farm, genomes = farm_segment()
            else:
                farm, genomes = farm_segment()
                limit = _limit_rate(pool, args.experiment, genomes)
                generational = _limit_rate(pool, args.experiment, genomes, size)
            pairs.append({"farm": round(farm, 2), "limit": round(limit, 2), "pool": round(generational, 2),
                          "evaluations": len(genomes), "farm_first": k % 2 == 0})
            print(json.dumps(pairs[-1]), file=sys.stderr, flush=True)
        out = {"experiment": args.experiment, "workers": args.workers, "pairs": pairs}
        farm_time = sum(p["evaluations"] / p["farm"] for p in pairs)
        for side in ("limit", "pool"):
            ratios = sorted(p["farm"] / p[side] for p in pairs)
            out[f"farm_over_{side}_total"] = round(sum(p["evaluations"] / p[side] for p in pairs) / farm_time, 3)
            out[f"farm_over_{side}_median"] = round(statistics.median(ratios), 3)
            out[f"farm_over_{side}_range"] = [round(ratios[0], 3), round(ratios[-1], 3)]
        print(json.dumps({**out, "cpu_steal_share": steal.share()}))
    finally:
        pool.shutdown(cancel_futures=True)
        session.close()
        stop_all((workers, server), tmp)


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
    from evofarm.net.session import make_config, open_session

    class Synthetic(client_mod.Worker):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self.experiments.evaluator = lambda exp: self  # experiments are fetched as usual, never simulated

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


def _noop_task(payload: bytes) -> int:
    return len(payload)


def _pool_noop_rate(n: int, tasks: int = 20000, in_flight: int = 8) -> float:
    """No-op round trips per second through a concurrent.futures process pool of n processes,
    with 5 KB tasks and 8 in flight, as the issue's peer was measured (5,300/s on this
    machine; ../shared/zenoh-notes.md), after a warm-up."""
    from collections import deque

    payloads = [os.urandom(5000) for _ in range(64)]
    with cf.ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as pool:
        def run(count: int) -> None:
            flying = deque(pool.submit(_noop_task, payloads[i % 64]) for i in range(in_flight))
            for i in range(count):
                flying.popleft().result()
                flying.append(pool.submit(_noop_task, payloads[i % 64]))
            for f in flying:
                f.result()

        run(1000)
        start = time.perf_counter()
        run(tasks)
        return tasks / (time.perf_counter() - start)


def cmd_synthetic(args) -> None:
    """Rounds of: the ideal (busy loops in N processes), the farm with 10 ms evaluations, the
    ideal again (the farm is read against the mean of the two), the farm with no-op ones
    (``--noop-only``: that one alone) next to a process pool with no-op tasks; the efficiency
    is the median of the rounds' farm/ideal ratios (this machine's speed drifts over minutes:
    an ideal measured once gave 118/s and 200/s an hour apart), and the no-op rate is read
    against the pool's in the same round (the pool alone made 3,770-10,650/s within an hour).
    Odd rounds run the pool first, even ones the farm."""
    rounds, steal = [], Steal()
    for k in range(args.rounds):
        row = {}
        if not args.noop_only:  # the ideal before and after the farm: its mean is what the farm is read against
            before = _synthetic_ideal(args.workers, 10.0)
            row["farm_10ms_per_s"] = round(farm_rate("darwin-e16", args.workers, 1000,
                                                     _synthetic_fleet_cmd(args.workers, 10.0))["rate"], 1)
            after = _synthetic_ideal(args.workers, 10.0)
            row["ideal_10ms_per_s"] = round((before + after) / 2, 1)
            row["ideal_before_after"] = [round(before, 1), round(after, 1)]
        pool = _pool_noop_rate(args.workers) if k % 2 == 0 else None
        noop = farm_rate("darwin-e16", args.workers, 20000, _synthetic_fleet_cmd(args.workers, 0.0), warmup=2000)["rate"]
        pool = pool or _pool_noop_rate(args.workers)
        rounds.append({**row, "noop_round_trips_per_s": round(noop, 1), "pool_noop_per_s": round(pool, 1),
                       "noop_over_pool": round(noop / pool, 3)})
        print(json.dumps(rounds[-1]), file=sys.stderr, flush=True)
    out = {"workers": args.workers, "rounds": rounds}
    if not args.noop_only:
        eff = sorted(r["farm_10ms_per_s"] / r["ideal_10ms_per_s"] for r in rounds)
        out.update(efficiency_10ms_median=round(statistics.median(eff), 3),
                   efficiency_10ms_range=[round(eff[0], 3), round(eff[-1], 3)])
    noops = sorted(r["noop_round_trips_per_s"] for r in rounds)
    ratios = sorted(r["noop_over_pool"] for r in rounds)
    print(json.dumps({**out, "noop_round_trips_per_s_median": statistics.median(noops),
                      "noop_range": [noops[0], noops[-1]], "noop_over_pool_median": statistics.median(ratios),
                      "noop_over_pool_range": [ratios[0], ratios[-1]], "cpu_steal_share": steal.share()}))


# ---- capacity ----------------------------------------------------------------------------------------


def simulated_workers(port: int, farms: str | list[str], n: int, seconds: float, eval_ms: float, out,
                      durations: list[float] | None = None, seed: int | None = None, prefetch: int = 0,
                      descriptors: int = 0) -> None:
    """n simulated workers sharing one session, driven by one thread (threads blocking in
    their own queries cost this 2-core machine more than the server they load): each one asks
    its farm (worker i serves ``farms[i % len(farms)]``), evaluates (returns at once, waits
    0.5-1.5x ``eval_ms``, or waits a time drawn from ``durations``, in seconds, without using
    the CPU) and reports, its report asking for the next tasks. With ``prefetch`` it holds
    tasks as `worker.client` does: a batch of about 100 ms of evaluation plus ``prefetch``,
    within the server's cap (``hold``), so it evaluates while the next ones come. Puts
    (results, dispatch latencies, seconds spent evaluating, seconds of tasks held, most held
    at once, reports asking for tasks, those the farm had none for) on ``out``. A dispatch
    latency is a report asking for tasks sent -> its tasks received; a report the farm has
    none for (its grid has nothing more to hand out) is counted apart: its worker waits for
    work, not for the dispatch. With ``descriptors`` each result carries that many behaviour
    descriptors in [0, 1) and a random fitness (for a map-elites farm's archive to file)."""
    import heapq
    import queue
    import random
    from collections import deque

    import zenoh

    from evofarm.common import wire
    from evofarm.server.service import take
    from evofarm.worker.client import batch_size

    farms = [farms] if isinstance(farms, str) else farms
    session = _probe(port)
    events: queue.SimpleQueue = queue.SimpleQueue()  # (worker, query number, reply bytes or None: it ended)
    sent: dict[int, float] = {}  # open reports that ask for tasks -> when they went
    latencies: list[float] = []
    asking = unanswered = 0
    count, busy, stop_at = 0, 0.0, time.perf_counter() + seconds
    ids = [f"cap-{os.getpid()}-{i}" for i in range(n)]
    farm_of = [farms[i % len(farms)] for i in range(n)]
    tokens = [session.liveliness().declare_token(f"evofarm/{farm_of[i]}/alive/{w}")  # registered, as workers are
              for i, w in enumerate(ids)]
    ready = [deque() for _ in range(n)]  # tasks in hand, not yet evaluated
    done: list[list[dict]] = [[] for _ in range(n)]  # evaluated, not yet reported
    asked: list[dict[int, int]] = [{} for _ in range(n)]  # open queries that ask for tasks -> tasks still owed
    working = [False] * n
    cap = [1 + prefetch] * n  # what the server lets it hold (each `tasks` reply says)
    mean_s = (sum(durations) / len(durations)) if durations else eval_ms / 1000
    batch = [1] * n
    serial = 0
    held = 0  # tasks leased to these workers and not yet reported

    def hold(i: int) -> int:
        batch[i] = min(batch_size(mean_s) if prefetch else 1, max(1, cap[i] - prefetch))
        return min(batch[i] + prefetch, cap[i])

    def query(i: int, key: str, payload: bytes, wanted: int) -> int:
        nonlocal serial
        serial += 1
        g = serial
        if wanted:
            asked[i][g] = wanted
        session.get(key, zenoh.handlers.Callback(
            lambda r: events.put((i, g, r.ok.payload.to_bytes() if r.ok is not None else b"")),
            lambda: events.put((i, g, None))), payload=payload, timeout=5.0, consolidation=zenoh.ConsolidationMode.NONE)
        return g

    def step(i: int) -> None:
        """What the worker does next, as `worker.client` does it: report a full batch (or what it
        has when no more tasks are coming), evaluate what it holds, or ask when it has nothing."""
        nonlocal count, busy, held, asking
        if working[i]:
            return
        owed = sum(asked[i].values())
        if done[i] and (len(done[i]) >= batch[i] or not asked[i]):
            want = max(0, hold(i) - len(ready[i]) - owed)
            count, held = count + len(done[i]), held - len(done[i])
            g = query(i, f"evofarm/{farm_of[i]}/result", wire.encode("report", worker=ids[i], host="bench", next=want,
                      results=[{"task_id": t["task_id"], "lease": t["lease"], "outcome": "result", **result()}
                               for t in done[i]]), want)
            if want:
                sent[g], asking = time.perf_counter(), asking + 1
            done[i] = []
        if ready[i]:
            task, now = ready[i].popleft(), time.perf_counter()
            if durations or eval_ms > 0:
                d = rng.choice(durations) if durations else rng.uniform(0.5, 1.5) * eval_ms / 1000
                busy += min(d, max(0.0, stop_at - now))
                working[i] = True
                heapq.heappush(evaluating, (now + d, i, task))
            else:
                done[i].append(task)
                step(i)
        elif not done[i] and not asked[i]:
            query(i, f"evofarm/{farm_of[i]}/task", wire.encode("get_task", worker=ids[i], host="bench", wait_s=1.0,
                                                               count=hold(i)), hold(i))

    def result() -> dict:
        if not descriptors:
            return {"fitness": 1.0}
        return {"fitness": rng.random(), "components": {"N": 640, "descriptors": [rng.random() for _ in range(descriptors)]}}

    rng, evaluating = random.Random(os.getpid() if seed is None else seed), []  # (when done, worker, task): a heap
    held_s, most, last = 0.0, 0, time.perf_counter()
    for i in range(n):
        step(i)
    while time.perf_counter() < stop_at:
        t = time.perf_counter()
        held_s += held * (t - last)
        last, most = t, max(most, held)
        while evaluating and evaluating[0][0] <= time.perf_counter():
            _, i, task = heapq.heappop(evaluating)
            working[i] = False
            done[i].append(task)
            step(i)
        wait = 0.5 if not evaluating else max(0.0, evaluating[0][0] - time.perf_counter())
        try:
            i, g, data = take(events, wait)  # events.get(timeout=wait) can hang (see `take`)
        except queue.Empty:
            continue
        if data is None:  # the query ended (with or without its tasks)
            if asked[i].pop(g, None) is not None:
                unanswered += sent.pop(g, None) is not None  # a report the farm had no task for
                step(i)
            continue
        if data == b"" or g not in asked[i]:
            continue
        msg = wire.decode(data)
        if msg["type"] != "tasks":
            continue
        if g in sent:
            latencies.append(time.perf_counter() - sent.pop(g))
        asked[i].pop(g)  # what else this query brings (its ack, its end) is stale: its tasks are here
        cap[i] = msg.get("hold", cap[i])
        ready[i].extend(msg["tasks"])
        held += len(msg["tasks"])
        step(i)
    session.close()
    out.put((count, latencies, busy, held_s, most, asking, unanswered))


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
    procs = [ctx.Process(target=simulated_workers, args=(port, "cap", per, args.seconds, args.eval_ms, out))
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
        "simulated_workers": per * args.processes, "eval_ms": args.eval_ms, "seconds": args.seconds,
        "round_trips_per_s": round(total / args.seconds, 1),
        "dispatch_latency_median_ms": round(1000 * statistics.median(lat), 2),
        "dispatch_latency_p99_ms": round(1000 * lat[int(0.99 * (len(lat) - 1))], 2),
        "dispatch_latency_p999_ms": round(1000 * lat[int(0.999 * (len(lat) - 1))], 2),
        "dispatch_latency_max_ms": round(1000 * lat[-1], 2),
    }))


# ---- cost ----------------------------------------------------------------------------------------


def _thread_cpu(pid: int) -> dict[str, float]:
    """CPU seconds per thread name of a process (Linux /proc)."""
    tick, out = os.sysconf("SC_CLK_TCK"), {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        out[f"{name}#{task.name}"] = (int(fields[11]) + int(fields[12])) / tick
    return out


def cmd_cost(args) -> None:
    """One server and one synthetic worker: CPU per result of each of their threads (Zenoh's own
    threads are named by their runtime: rx-*, tx-*, net-*, acc-*, app-*)."""
    port, tmp = free_port(), Path(tempfile.mkdtemp(prefix="bench-cost-"))
    server = subprocess.Popen(
        [EVOFARM, "server", "darwin-e16", "--listen", f"tcp/127.0.0.1:{port}", "--run-dir", str(tmp / "run"),
         "--farm", "bench", "--seed", "1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    worker = subprocess.Popen(
        [sys.executable, "-m", "tests.benchmarks.bench_farm", "synthetic-worker", "--eval-ms", str(args.eval_ms),
         "--connect", f"tcp/127.0.0.1:{port}", "--farm", "bench"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    session = _probe(port)
    try:
        while (st := _status(session, "bench")) is None or st["evaluations"] < 200:
            time.sleep(0.5)
        before = {"server": _thread_cpu(server.pid), "worker": _thread_cpu(worker.pid)}
        t0, e0 = time.perf_counter(), st["evaluations"]
        time.sleep(args.seconds)
        after = {"server": _thread_cpu(server.pid), "worker": _thread_cpu(worker.pid)}
        n = _status(session, "bench")["evaluations"] - e0
        out = {"eval_ms": args.eval_ms, "results_per_s": round(n / (time.perf_counter() - t0), 1)}
        for who in before:
            per: dict[str, float] = {}
            for key, cpu in after[who].items():
                name = key.split("#")[0].rstrip("0123456789").rstrip("-") or key
                per[name] = per.get(name, 0.0) + cpu - before[who].get(key, 0.0)
            out[f"{who}_us_per_result"] = {k: round(1e6 * v / n) for k, v in sorted(per.items(), key=lambda kv: -kv[1]) if v > 0}
        print(json.dumps(out))
    finally:
        session.close()
        stop_all((worker, server), tmp)


# ---- the server's loop alone ---------------------------------------------------------------


class _Query:
    """What the server's handlers use of a Zenoh query (its payload, replies, drop): here the
    report is handed over in the same process, so that only the server's own work is timed."""

    key_expr = "evofarm/bench/result"

    class _Payload:
        def __init__(self, data: bytes):
            self._data = data

        def to_bytes(self) -> bytes:
            return self._data

    def __init__(self, data: bytes):
        self.payload, self.replies = self._Payload(data), []

    def reply(self, key, data: bytes) -> None:
        self.replies.append(data)

    def drop(self) -> None:
        pass


def cmd_serverloop(args) -> None:
    """Two simulated workers, each holding up to a batch of 8 tasks, report no-op results
    (fitness: the sum of the genome) to `FarmService`'s handler in this process, and take the
    tasks it returns: the server's decoding, leases, tournaments, mutation, journal (with its
    fsyncs on their thread), replies. Time per result over the whole run and per 400 results
    (this VM's speed swings: the fastest stretches say most). Under callgrind the instruction
    count is what to compare: the same for the same code, run to run (``--instructions``).
    ``--pause-ms`` waits that long before each report (outside the timing), as the server's
    thread does between reports when evaluations take time: the same work then runs cold."""
    if args.instructions:
        return _serverloop_instructions(args.results)
    import msgpack

    from evofarm.common import wire
    from evofarm.server.runner import new_run
    from evofarm.server.service import FarmService, ServiceSettings

    tmp = Path(tempfile.mkdtemp(prefix="bench-loop-"))
    run = new_run(_load("darwin-e16"), tmp / "run", "bench", 1, max_evaluations=10**9)
    server = FarmService(None, run.farm, run.experiment, run.scheduler, run.store, run.journal, ServiceSettings())
    server.journal.start_syncing(on_durable=lambda: None, window_s=server.settings.commit_window_s)
    held: dict[str, list] = {"a": [], "b": []}

    def take_tasks(worker: str, query: _Query) -> None:
        for data in query.replies:
            msg = msgpack.unpackb(data)
            if msg["type"] == "tasks":
                held[worker].extend(msg["tasks"])

    def ask(worker: str) -> None:
        q = _Query(msgpack.packb({"v": wire.PROTOCOL, "type": "get_task", "worker": worker, "host": "h", "count": 8}))
        server._handle("task", q, time.monotonic())
        take_tasks(worker, q)

    for worker in held:
        run.scheduler.register(worker, time.monotonic())
        ask(worker)
    done, served, chunk, chunks = 0, 0.0, [0.0, 0], []
    try:
        while done < args.results:
            for worker, tasks in held.items():
                batch, held[worker] = tasks[:8], tasks[8:]
                if not batch:
                    ask(worker)
                    continue
                results = [{"task_id": t["task_id"], "lease": t["lease"], "outcome": "result",
                            "fitness": float(np.frombuffer(t["genome"]["values"], "<f8").sum()),
                            "components": {"fitness": 1.0}, "eval_s": 0.0} for t in batch]
                q = _Query(msgpack.packb({"v": wire.PROTOCOL, "type": "report", "worker": worker, "host": "h",
                                          "results": results, "next": len(batch)}))
                if args.pause_ms:
                    time.sleep(args.pause_ms / 1000.0)
                t0 = now = time.monotonic()
                server._handle("result", q, now)
                server._make_durable(now)
                spent = time.monotonic() - t0
                take_tasks(worker, q)
                done, served = done + len(batch), served + spent
                chunk = [chunk[0] + spent, chunk[1] + len(batch)]
                if chunk[1] >= 400:
                    chunks.append(chunk[0] / chunk[1])
                    chunk = [0.0, 0]
    finally:
        server.journal.close()
        shutil.rmtree(tmp, ignore_errors=True)
    chunks.sort()
    print(json.dumps({"results": done, "pause_ms": args.pause_ms, "server_us_per_result": round(1e6 * served / done, 1),
                      "per_400_fastest_us": round(1e6 * chunks[0], 1) if chunks else None,
                      "per_400_median_us": round(1e6 * statistics.median(chunks), 1) if chunks else None}))


def _serverloop_instructions(results: int) -> None:
    """Instructions per result: two runs under callgrind, of N and 3N results; their difference
    over 2N leaves out the start (imports, the run directory)."""
    import re

    if shutil.which("valgrind") is None:
        sys.exit("serverloop --instructions needs valgrind (apt install valgrind)")
    counts = []
    for n in (results, 3 * results):
        out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, "-m",
                              "tests.benchmarks.bench_farm", "serverloop", "--results", str(n)],
                             capture_output=True, text=True, check=True)
        counts.append(int(re.search(r"Collected : (\d+)", out.stderr).group(1)))
    print(json.dumps({"instructions_per_result": round((counts[1] - counts[0]) / (2 * results)),
                      "runs": {results: counts[0], 3 * results: counts[1]}}))


# ---- generations --------------------------------------------------------------------------------


def makespan(durations, workers: int) -> float:
    """Wall time of durations run in order by workers that each take the next one when free."""
    import heapq

    free = [0.0] * workers
    for d in durations:
        heapq.heappush(free, heapq.heappop(free) + d)
    return max(free)


def cmd_generations(args) -> None:
    """The pool's structural loss: times each of a run's last evaluations (CPU time, one
    process), then schedules them on N workers freely and in generations of grid size."""
    from evofarm.server import journal
    from evofarm.server.run_store import RunStore
    from evofarm.server.runner import load_run_experiment
    from evofarm.worker.evaluation import Evaluator

    run_dir = Path(args.run)
    results = sum(1 for r in journal.read(run_dir / "journal.bin").records if r.get("k") == "result")
    genomes = evaluated_genomes(run_dir, (max(0, results - args.evaluations), results))
    exp = load_run_experiment(RunStore(run_dir))
    ev, durations = Evaluator(exp), []
    for g in genomes:
        t0 = time.process_time()
        ev.evaluate(np.asarray(g))
        durations.append(time.process_time() - t0)
    size = exp.evolution.rows * exp.evolution.cols
    free = makespan(durations, args.workers)
    generational = sum(makespan(durations[k : k + size], args.workers) for k in range(0, len(durations), size))
    ms = sorted(1000 * d for d in durations)
    print(json.dumps({
        "run": str(run_dir), "evaluations": len(durations), "workers": args.workers, "generation": size,
        "eval_ms_median": round(statistics.median(ms), 1), "eval_ms_max": round(ms[-1], 1),
        "limit_s": round(free, 3), "generational_s": round(generational, 3),
        "limit_over_pool": round(generational / free, 3),
    }))


def cmd_checkpoint(args) -> None:
    """Times what `RunStore.write_checkpoint` does with a run's state (rebuilt from its run
    directory, best of 3 x 10), side by side: genome values as text (version 2, now) and as
    lists of floats (version 1); then the whole write, fsyncs included (median of 20)."""
    import gzip
    import timeit

    from evofarm.common.genome import unpack_values
    from evofarm.server.run_store import RunStore
    from evofarm.server.runner import read_run

    state = {"journal_records": 0, "strategy": read_run(Path(args.run)).strategy.state_dict()}
    floats = json.loads(json.dumps(state))
    for ind in floats["strategy"]["cells"] + [floats["strategy"]["best"]]:
        if ind is not None:
            ind["values"] = unpack_values(ind["values"]).tolist()
    best = lambda f: min(timeit.repeat(f, number=10, repeat=3)) / 10 * 1000  # noqa: E731
    out = {"run": args.run, "genomes": len(state["strategy"]["cells"])}
    for name, st in (("text", state), ("floats", floats)):
        encoded = json.dumps(st).encode()
        out[name] = {"json_bytes": len(encoded), "json_ms": round(best(lambda: json.dumps(st)), 2),
                     "gzip1_ms": round(best(lambda: gzip.compress(encoded, compresslevel=1)), 2),
                     "gzip1_bytes": len(gzip.compress(encoded, compresslevel=1))}
    store = RunStore(Path(tempfile.mkdtemp(prefix="bench-ckpt-")))
    writes = []
    for _ in range(20):
        t0 = time.perf_counter()
        store.write_checkpoint(state)
        writes.append(1000 * (time.perf_counter() - t0))
    shutil.rmtree(store.path, ignore_errors=True)
    out["write_ms_median"] = round(statistics.median(writes), 2)
    print(json.dumps(out))


def cmd_pings(args) -> None:
    """What a round of pings costs this process, per ping, with the pongs read two ways side by
    side: a channel per ping (what the server does) and a callback handler (a Python thread per
    get in zenoh-python). N queryables on a second session answer at once."""
    import queue

    import zenoh

    from evofarm.net.session import make_config

    port = free_port()
    router = zenoh.open(make_config("router", listen=[f"tcp/127.0.0.1:{port}"]))
    peer = _probe(port)
    answer = [peer.declare_queryable(f"bench/ping/w{i}", lambda q: (q.reply(q.key_expr, b"pong"), q.drop()))
              for i in range(args.workers)]
    pongs: queue.SimpleQueue = queue.SimpleQueue()

    def on_reply(reply):
        if reply.ok is not None:
            pongs.put(reply.ok.payload.to_bytes())

    def one_round(way: str) -> None:
        channels = []
        for i in range(args.workers):
            handler = zenoh.handlers.FifoChannel(2) if way == "channel" else on_reply
            channels.append(router.get(f"bench/ping/w{i}", handler, payload=b"ping", timeout=2.0))
        time.sleep(0.3)
        if way == "channel":
            for replies in channels:
                try:
                    while (reply := replies.try_recv()) is not None:
                        on_reply(reply)
                except zenoh.ZError:  # empty and over
                    pass

    out = {"pinged": args.workers, "rounds": args.rounds}
    try:
        time.sleep(1.0)
        for way in ("channel", "callback") * 2:
            before, got = time.process_time(), 0
            for _ in range(args.rounds):
                one_round(way)
            while not pongs.empty():
                pongs.get()
                got += 1
            cost = 1000 * (time.process_time() - before) / (args.workers * args.rounds)
            out.setdefault(f"{way}_ms_per_ping", []).append(round(cost, 3))
            out[f"{way}_pongs"] = got
    finally:
        for q in answer:
            q.undeclare()
        peer.close()
        router.close()
    print(json.dumps(out))


def cmd_busy(args) -> None:
    """A farm of N local workers: the share of a window's wall time each worker spent inside its
    evaluations (reported eval_s), and the evaluation rate. An evaluation reported in the window
    counts whole, so a short window can read slightly above 1."""
    port, tmp = free_port(), Path(tempfile.mkdtemp(prefix="bench-busy-"))
    server = subprocess.Popen(
        [EVOFARM, "server", args.experiment, "--listen", f"tcp/127.0.0.1:{port}", "--run-dir", str(tmp / "run"),
         "--farm", "bench", "--seed", "1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    workers = subprocess.Popen([EVOFARM, "worker", "--procs", str(args.workers), "--connect", f"tcp/127.0.0.1:{port}",
                                "--farm", "bench"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    session = _probe(port)
    try:
        while (st := _status(session, "bench")) is None or st["evaluations"] < 10 * args.workers:
            time.sleep(0.5)
        t0, e0 = time.perf_counter(), st["evaluations"]
        before = {w["id"]: (w["evaluations"], w["mean_eval_s"] or 0.0) for w in st["workers"]}
        time.sleep(args.seconds)
        st = _status(session, "bench")
        wall = time.perf_counter() - t0
        out = {"experiment": args.experiment, "workers": [], "rate_per_s": round((st["evaluations"] - e0) / wall, 2)}
        for w in st["workers"]:
            n0, m0 = before.get(w["id"], (0, 0.0))
            n, spent = w["evaluations"] - n0, w["evaluations"] * (w["mean_eval_s"] or 0.0) - n0 * m0
            out["workers"].append({"id": w["id"], "evaluations": n, "mean_eval_s": round(spent / max(n, 1), 4),
                                   "busy": round(spent / wall, 3)})
        out["busy_total"] = round(sum(w["busy"] for w in out["workers"]), 3)
        print(json.dumps(out))
    finally:
        session.close()
        stop_all((workers, server), tmp)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("efficiency")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--evaluations", type=int, default=600)
    p.add_argument("--experiments", nargs="+", default=["darwin-e16"])
    p.add_argument("--rounds", type=int, default=3, help="rounds of farm, limit and pool, back to back")
    p.set_defaults(func=cmd_efficiency)
    p = sub.add_parser("interleaved")
    p.add_argument("experiment", nargs="?", default="tests/benchmarks/full-length.toml")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--pairs", type=int, default=10, help="farm and limit segments, alternating")
    p.add_argument("--seconds", type=float, default=15.0, help="length of a farm segment")
    p.set_defaults(func=cmd_interleaved)
    p = sub.add_parser("synthetic")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--noop-only", action="store_true", help="only the no-op farm (round trips per second)")
    p.set_defaults(func=cmd_synthetic)
    p = sub.add_parser("capacity")
    p.add_argument("--workers", type=int, default=500)
    p.add_argument("--processes", type=int, default=4)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--eval-ms", type=float, default=0.0, help="each evaluation waits 0.5-1.5x this (no CPU)")
    p.add_argument("--experiment", default=str(Path(__file__).with_name("capacity.toml")))
    p.set_defaults(func=cmd_capacity)
    p = sub.add_parser("cost")
    p.add_argument("--eval-ms", type=float, default=0.0)
    p.add_argument("--seconds", type=float, default=8.0)
    p.set_defaults(func=cmd_cost)
    p = sub.add_parser("generations")
    p.add_argument("run", help="a run directory (its journal says what was evaluated)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--evaluations", type=int, default=600, help="the run's last N evaluations")
    p.set_defaults(func=cmd_generations)
    p = sub.add_parser("checkpoint")
    p.add_argument("run", help="a run directory")
    p.set_defaults(func=cmd_checkpoint)
    p = sub.add_parser("pings")
    p.add_argument("--workers", type=int, default=500)
    p.add_argument("--rounds", type=int, default=6)
    p.set_defaults(func=cmd_pings)
    p = sub.add_parser("serverloop")
    p.add_argument("--results", type=int, default=20000)
    p.add_argument("--pause-ms", type=float, default=0.0, help="idle this long before each report (cold caches)")
    p.add_argument("--instructions", action="store_true",
                   help="instructions per result under callgrind (runs of N and 3N results; try --results 1000)")
    p.set_defaults(func=cmd_serverloop)
    p = sub.add_parser("busy")
    p.add_argument("experiment", nargs="?", default="tests/benchmarks/full-length.toml")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seconds", type=float, default=40.0)
    p.set_defaults(func=cmd_busy)
    p = sub.add_parser("synthetic-worker")
    p.set_defaults(func=None)
    args, rest = parser.parse_known_args(argv)
    if args.cmd == "synthetic-worker":
        sys.exit(synthetic_worker_main(rest))
    args.func(args)


if __name__ == "__main__":
    main()

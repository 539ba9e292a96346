"""Fleet-scale benchmarks: simulated workers whose evaluations wait (without the CPU) for times
drawn from a recorded darwin-e16 run's evaluations, so that the cores are not the limit.

  one-farm  one darwin-e16 farm served by 2, 8, 16, 32 and 64 workers: evaluations per second
            against the ideal (every worker evaluating all the time: workers / mean time) and
            against a generational pool (generations of 56 with the same times, each waiting
            for its slowest); and the grid's own limit: the individuals in flight at once
  study     20 farms on one router served by 500 simulated workers evaluating about 1 s each
            (the same times scaled to a mean of 1 s; 25 workers per farm): the workers'
            utilisation (time evaluating / workers x wall time), the dispatch latency (a
            report asking for tasks sent -> its tasks received: median, p99) and the share of
            reports the farm had no task for (its grid had nothing more out to give)

The simulated workers hold tasks as `evofarm worker` does (a batch of about 100 ms of
evaluation plus `--prefetch`, default 1, within the server's cap), so they evaluate while
their next tasks come.

A recorded evaluation's time is its frames times the frame cost of a full evaluation measured
here first (a 640-frame darwin-e16 evaluation, standing), the time a worker of this machine
would take.

Run: .venv/bin/python -m tests.benchmarks.bench_fleet one-farm|study [--run RUN_DIR] [--seconds S]
     .venv/bin/python -m tests.benchmarks.bench_fleet one-farm --experiment tests/benchmarks/map-elites-fleet.toml \
         --descriptors 3 --workers 64 256   (one map-elites farm of 1,024 candidates: a fleet the grid cannot use)
     .venv/bin/python -m tests.benchmarks.bench_fleet record --run RUN_DIR   (rewrites the recording)
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import random
import statistics
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from .bench_farm import EVOFARM, free_port, makespan, simulated_workers, stop_all

HERE = Path(__file__).resolve().parent
FRAMES = HERE / "darwin-e16-frames.json"  # the last 2,000 evaluations of a 6,000-evaluation darwin-e16 run
GRID = 56


def frame_seconds() -> float:
    """One frame's cost in a full evaluation on this machine (darwin-e16, standing, 640 frames)."""
    import numpy as np

    from evofarm.common.experiment import FitnessSection, load_experiment
    from evofarm.robots import catalog
    from evofarm.worker.evaluation import Evaluator

    exp = load_experiment("darwin-e16", catalog())
    exp = replace(exp, fitness=replace(FitnessSection(version="F2"), h_min=0.0))
    values = exp.template().random(np.random.default_rng(0)).values
    values[exp.shape.n_neurons + exp.shape.n_hidden :] = 0.0
    ev = Evaluator(exp)
    ev.evaluate(values)
    t0 = time.perf_counter()
    ev.evaluate(values)
    ev.close()
    return (time.perf_counter() - t0) / exp.simulation.frames


def recorded_frames(run_dir: Path, last: int) -> list[int]:
    """The run's last ``last`` evaluations' frames simulated (N + 1 of each slope)."""
    from evofarm.server import journal

    results = [r for r in journal.read(run_dir / "journal.bin").records if r.get("k") == "result"]
    frames = []
    for r in results[-last:]:
        d = r.get("d") or {}
        slopes = d.get("slopes") or [d]
        frames.append(sum(s.get("N", 0) + 1 for s in slopes))
    return frames


def recorded_durations(args, per_frame: float) -> list[float]:
    """Evaluation times: the frames of ``--run``'s last evaluations (default: the shipped
    recording, `FRAMES`) x ``per_frame``."""
    frames = recorded_frames(Path(args.run), args.last) if args.run else json.loads(FRAMES.read_text())["frames"]
    return [f * per_frame for f in frames]


def cmd_record(args) -> None:
    """Writes `FRAMES` from a darwin-e16 run directory."""
    frames = recorded_frames(Path(args.run), args.last)
    FRAMES.write_text(json.dumps({"run": "darwin-e16 --seed 1 --max-evaluations 6000 --workers 2",
                                  "last": len(frames), "frames": frames}) + "\n")
    print(f"{FRAMES}: {len(frames)} evaluations, mean {statistics.mean(frames):.1f} frames")


def start_server(tmp: Path, farm: str, port: int, router: bool, experiment: str = "darwin-e16") -> subprocess.Popen:
    where = ["--listen", f"tcp/127.0.0.1:{port}"] if router else ["--connect", f"tcp/127.0.0.1:{port}"]
    return subprocess.Popen([EVOFARM, "server", experiment, *where, "--run-dir", str(tmp / farm), "--farm", farm,
                             "--seed", "1"], stdout=subprocess.DEVNULL, stderr=open(tmp / f"{farm}.err", "w"),
                            start_new_session=True)


def drive(port: int, farms: list[str], workers: int, seconds: float, durations: list[float], processes: int,
          prefetch: int, descriptors: int = 0) -> dict:
    """Runs ``workers`` simulated workers in ``processes`` processes; their totals."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    per = [workers // processes + (1 if k < workers % processes else 0) for k in range(processes)]
    # Each process' workers serve the farms in turn, starting where the previous process' ended.
    starts = [sum(per[:k]) for k in range(processes)]
    procs = [ctx.Process(target=simulated_workers,
                         args=(port, [farms[(s + i) % len(farms)] for i in range(len(farms))], n, seconds, 0.0, out,
                               durations, 1000 + k, prefetch, descriptors))
             for k, (n, s) in enumerate(zip(per, starts)) if n]
    for p in procs:
        p.start()
    got = [out.get(timeout=seconds + 120) for _ in procs]
    for p in procs:
        p.join(30)
    lat = sorted(x for g in got for x in g[1])
    return {"results": sum(g[0] for g in got), "busy_s": sum(g[2] for g in got),
            "in_flight_s": sum(g[3] for g in got), "most_in_flight": sum(g[4] for g in got),
            "latency_median_ms": 1000 * statistics.median(lat) if lat else None,
            "latency_p99_ms": 1000 * lat[int(0.99 * (len(lat) - 1))] if lat else None,
            "reports_without_task": sum(g[6] for g in got) / max(1, sum(g[5] for g in got))}


def generational_rate(durations: list[float], workers: int, generations: int = 200) -> float:
    """Evaluations per second of a pool that waits for each generation of 56 to finish."""
    rng = random.Random(7)
    total = sum(makespan([rng.choice(durations) for _ in range(GRID)], workers) for _ in range(generations))
    return GRID * generations / total


def cmd_one_farm(args) -> None:
    per_frame = args.frame_ms / 1000 if args.frame_ms else frame_seconds()
    durations = recorded_durations(args, per_frame)
    mean = statistics.mean(durations)
    print(json.dumps({"run": str(args.run or FRAMES.name), "evaluations_drawn_from": len(durations), "frame_ms": round(per_frame * 1000, 4),
                      "eval_ms_mean": round(1000 * mean, 2), "eval_ms_median": round(1000 * statistics.median(durations), 2),
                      "eval_ms_max": round(1000 * max(durations), 2)}), flush=True)
    for workers in args.workers:
        tmp = Path(tempfile.mkdtemp(prefix="bench-fleet-"))
        port = free_port()
        server = start_server(tmp, "fleet", port, router=True, experiment=args.experiment)
        try:
            time.sleep(6.0 if args.descriptors else 2.0)  # ribs' import takes seconds
            got = drive(port, ["fleet"], workers, args.seconds, durations, min(4, workers), args.prefetch,
                        args.descriptors)
        finally:
            stop_all([server], tmp)
        rate = got["results"] / args.seconds
        ideal = workers / mean
        pool = generational_rate(durations, workers)
        print(json.dumps({"workers": workers, "evaluations_per_s": round(rate, 1), "ideal_per_s": round(ideal, 1),
                          "farm_over_ideal": round(rate / ideal, 3), "pool_per_s": round(pool, 1),
                          "pool_over_ideal": round(pool / ideal, 3), "farm_over_pool": round(rate / pool, 3),
                          "utilisation": round(got["busy_s"] / (workers * args.seconds), 3),
                          "mean_in_flight": round(got["in_flight_s"] / args.seconds, 1),
                          "most_in_flight": got["most_in_flight"]}), flush=True)


def cmd_study(args) -> None:
    per_frame = args.frame_ms / 1000 if args.frame_ms else frame_seconds()
    durations = recorded_durations(args, per_frame)
    scale = args.eval_s / statistics.mean(durations)
    durations = [d * scale for d in durations]
    tmp = Path(tempfile.mkdtemp(prefix="bench-fleet-study-"))
    port = free_port()
    router = subprocess.Popen([EVOFARM, "router", "--listen", f"tcp/127.0.0.1:{port}"], stdout=subprocess.DEVNULL,
                              stderr=open(tmp / "router.err", "w"), start_new_session=True)
    farms = [f"study-{k:02d}" for k in range(args.farms)]
    servers = []
    try:
        time.sleep(1.0)
        servers = [start_server(tmp, f, port, router=False) for f in farms]
        time.sleep(4.0)
        got = drive(port, farms, args.workers, args.seconds, durations, args.processes, args.prefetch)
    finally:
        stop_all([*servers, router], tmp)
    print(json.dumps({"farms": args.farms, "simulated_workers": args.workers, "eval_s_mean": args.eval_s,
                      "seconds": args.seconds, "results_per_s": round(got["results"] / args.seconds, 1),
                      "ideal_per_s": round(args.workers / args.eval_s, 1),
                      "utilisation": round(got["busy_s"] / (args.workers * args.seconds), 3),
                      "dispatch_latency_median_ms": round(got["latency_median_ms"], 2),
                      "dispatch_latency_p99_ms": round(got["latency_p99_ms"], 2),
                      "reports_without_task": round(got["reports_without_task"], 3)}))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("--run", required=True, help="a darwin-e16 run directory")
    rec.add_argument("--last", type=int, default=2000, help="its last N evaluations")
    rec.set_defaults(func=cmd_record)
    for name, func in (("one-farm", cmd_one_farm), ("study", cmd_study)):
        p = sub.add_parser(name)
        p.add_argument("--run", help=f"a darwin-e16 run directory whose evaluations are drawn (default: {FRAMES.name})")
        p.add_argument("--last", type=int, default=2000, help="its last N evaluations")
        p.add_argument("--frame-ms", type=float, help="a frame's cost (default: measured here first)")
        p.add_argument("--seconds", type=float, default=20.0)
        p.add_argument("--prefetch", type=int, default=1, help="tasks a worker holds beyond its batch (the worker's own default)")
        p.set_defaults(func=func)
    sub.choices["one-farm"].add_argument("--workers", type=int, nargs="+", default=[2, 8, 16, 32, 64])
    sub.choices["one-farm"].add_argument("--experiment", default="darwin-e16",
                                         help="the farm's experiment (map-elites: give --descriptors too)")
    sub.choices["one-farm"].add_argument("--descriptors", type=int, default=0,
                                         help="each simulated result carries this many descriptors in [0, 1)")
    sub.choices["study"].add_argument("--farms", type=int, default=20)
    sub.choices["study"].add_argument("--workers", type=int, default=500)
    sub.choices["study"].add_argument("--processes", type=int, default=4)
    sub.choices["study"].add_argument("--eval-s", type=float, default=1.0)
    args = parser.parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main()

"""Probe: does `queue.SimpleQueue.get(timeout=T)` keep its timeout? On CPython 3.11 it may not:
a get that finds the queue empty and its lock free, and is descheduled past its deadline before
it looks again, waits until the next put, however long (the server's inbox guards against it
with `evofarm.server.service.take`). Each round sets up that state and gives the get a
watchdog that puts after 0.5 s; a get that returns the watchdog's item overstayed its timeout.
It shows up under load (here: three busy loops on 2 cores), not on an idle machine.

Run: .venv/bin/python -m tests.benchmarks.simplequeue_probe [--timeout-us 2] [--rounds 3000] [--load 3]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import queue
import threading
import time

from evofarm.server.service import take


def _spin(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


def overstays(get, timeout: float, rounds: int) -> int:
    q: queue.SimpleQueue = queue.SimpleQueue()
    late = 0
    for _ in range(rounds):
        try:
            q.get(timeout=1e-6)  # times out holding the queue's lock
        except queue.Empty:
            pass
        q.put(1)  # frees the lock
        q.get()  # takes the item: the queue is empty and its lock free
        watchdog = threading.Timer(0.5, lambda: q.put("watchdog"))
        watchdog.start()
        try:
            late += get(q, timeout) == "watchdog"
        except queue.Empty:
            pass
        watchdog.cancel()
        while not q.empty():
            q.get_nowait()
    return late


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--timeout-us", type=float, default=2.0)
    parser.add_argument("--rounds", type=int, default=3000)
    parser.add_argument("--load", type=int, default=3, help="busy processes meanwhile")
    args = parser.parse_args()
    timeout = args.timeout_us / 1e6
    ctx = mp.get_context("spawn")
    load = [ctx.Process(target=_spin, args=(120.0,), daemon=True) for _ in range(args.load)]
    for p in load:
        p.start()
    try:
        time.sleep(0.5)
        out = {"timeout_us": args.timeout_us, "rounds": args.rounds, "busy_processes": args.load}
        for name, get in (("plain_get", lambda q, t: q.get(timeout=t)), ("take", take)) * 2:
            out.setdefault(name + "_overstayed", []).append(overstays(get, timeout, args.rounds))
    finally:
        for p in load:
            p.terminate()
    print(json.dumps(out))


if __name__ == "__main__":
    main()

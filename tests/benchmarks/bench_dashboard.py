"""Benchmarks of the dashboard (SPEC 7, issue 6), measured side by side in one run.

  feed    no-op task round trips per second through the real server and 2 synthetic workers,
          with no dashboard and with 3 dashboards attached, alternating rounds; the ratio
          must stay within 5 %. `--as link` (default): each dashboard is the app's link to the
          farm (its session, subscription, decoding and validation of every feed message)
          without drawing: what dashboards cost the server. `--as app`: whole headless apps,
          drawing too; on this 2-core machine their drawing competes with the farm for the
          CPU (in use they run on the users' machines), so this ratio measures the machine
  update  the app's time to apply one farm state with 500 workers (and to draw it), in process

Run: .venv/bin/python -m tests.benchmarks.bench_dashboard feed|update [options]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import time


def headless_main(argv=None) -> int:
    """One dashboard without a terminal, following a farm until SIGTERM; prints its update times."""
    import os
    import signal

    os.nice(19)
    try:  # with autogroup scheduling, nice only counts inside the process's own session group
        with open("/proc/self/autogroup", "w") as f:
            f.write("19")
    except OSError:
        pass
    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", action="append")
    parser.add_argument("--farm")
    parser.add_argument("--link-only", action="store_true")
    args = parser.parse_args(argv)
    from evofarm.dashboard.app import DashboardApp
    from evofarm.dashboard.link import FarmLink
    from evofarm.net.session import make_config

    link = FarmLink(make_config("client", args.connect))
    if args.link_only:
        got = []
        stop = []
        signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
        link.open()
        link.watch(args.farm, got.append, lambda up: None)
        while not stop:
            time.sleep(0.1)
        link.close()
        sys.stderr.write(json.dumps({"feed_messages": len(got)}) + "\n")
        return 0
    app = DashboardApp(link, args.farm)

    async def run():
        async with app.run_test(size=(160, 50), headless=True) as pilot:
            stop = asyncio.Event()
            asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, stop.set)
            await stop.wait()
            await pilot.pause()

    asyncio.run(run())
    sys.stderr.write(json.dumps({"updates": app.updates, "mean_update_ms": 1000 * app.update_s / max(1, app.updates)}) + "\n")
    return 0


def cmd_feed(args) -> None:
    from .bench_farm import _synthetic_fleet_cmd, farm_rate

    dash = [sys.executable, "-m", "tests.benchmarks.bench_dashboard", "headless"]
    if args.as_ == "link":
        dash.append("--link-only")
    none, three = [], []
    for _ in range(args.rounds):
        none.append(farm_rate("darwin-e16", 2, args.evaluations, _synthetic_fleet_cmd(2, 0.0), warmup=2000)["rate"])
        three.append(farm_rate("darwin-e16", 2, args.evaluations, _synthetic_fleet_cmd(2, 0.0), warmup=2000,
                               observers=[dash] * 3)["rate"])
    print(json.dumps({"dashboards_as": args.as_, "no_dashboard_round_trips_per_s": [round(r, 1) for r in none],
                      "three_dashboards_round_trips_per_s": [round(r, 1) for r in three],
                      "ratio_of_medians": round(statistics.median(three) / statistics.median(none), 3)}))


def cmd_update(args) -> None:
    from evofarm.dashboard.app import DashboardApp
    from tests.dashboard.farm_state import farm_state

    base = farm_state(workers=args.workers, results=2 * args.workers)
    app = DashboardApp()
    apply_ms, frame_ms = [], []

    async def run():
        async with app.run_test(size=(160, 50)) as pilot:
            for k in range(args.updates):
                state = dict(base, evaluations=base["evaluations"] + k)
                state["workers"] = [dict(w, frame=(w["frame"] + 7 * k) % 640, last_pong_s=0.1 * (k % 20),
                                         evaluations=w["evaluations"] + k // 3) for w in base["workers"]]
                t0 = time.perf_counter()
                app.apply_status(state, now=float(k) * 0.5)
                t1 = time.perf_counter()
                await pilot.pause()  # the redraw
                t2 = time.perf_counter()
                if k:  # the first one builds the table
                    apply_ms.append(1000 * (t1 - t0))
                    frame_ms.append(1000 * (t2 - t0))

    asyncio.run(run())
    q = lambda xs, p: sorted(xs)[int(p * (len(xs) - 1))]  # noqa: E731
    print(json.dumps({"workers": args.workers, "updates": len(apply_ms),
                      "apply_ms_median": round(statistics.median(apply_ms), 1), "apply_ms_p99": round(q(apply_ms, 0.99), 1),
                      "apply_and_draw_ms_median": round(statistics.median(frame_ms), 1),
                      "apply_and_draw_ms_p99": round(q(frame_ms, 0.99), 1),
                      "feed_period_ms": 500}))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("feed")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--evaluations", type=int, default=15000)
    p.add_argument("--as", dest="as_", choices=["link", "app"], default="link")
    p.set_defaults(func=cmd_feed)
    p = sub.add_parser("update")
    p.add_argument("--workers", type=int, default=500)
    p.add_argument("--updates", type=int, default=40)
    p.set_defaults(func=cmd_update)
    sub.add_parser("headless")
    args, rest = parser.parse_known_args(argv)
    if args.cmd == "headless":
        sys.exit(headless_main(rest))
    args.func(args)


if __name__ == "__main__":
    main()

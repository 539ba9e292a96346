"""Watches a farm's state feed over Zenoh and prints one line a second: a client of the farm's
keys in 30 lines (the dashboard's link does the same, with reconnection and paging).

    python examples/watch_status.py tcp/127.0.0.1:7447 FARM [SECONDS]
"""

import json
import sys
import time

import zenoh

from evofarm.common import keys, wire

router, farm = sys.argv[1], sys.argv[2]
seconds = float(sys.argv[3]) if len(sys.argv) > 3 else float("inf")
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([router]))
conf.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(conf)
try:  # the server publishes its state twice a second while someone subscribes
    with session.declare_subscriber(keys.of(farm, "state")) as feed:
        end, last = time.monotonic() + seconds, 0.0
        while time.monotonic() < end:
            sample = feed.recv()
            status = wire.decode(sample.payload.to_bytes(), "status")["status"]
            if time.monotonic() - last >= 1.0:
                last = time.monotonic()
                best = status["best"]["fitness"] if status["best"] else None
                print(f"{farm}: {status['tournaments']} {status['unit']}, {status['evaluations']} evaluations, "
                      f"best {best}, {len(status['workers'])} workers", flush=True)
finally:
    session.close()  # without it Zenoh's threads keep the process alive

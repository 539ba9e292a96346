"""Chaos campaigns against real farms on loopback: kills, hostile messages, a full disk.

Each campaign starts real processes (a router, a server, a worker fleet), does its damage at
moments drawn from a seeded generator, and returns (and, from the command line, prints as
JSON) what it measured. `test_chaos.py` runs short versions in `make test`; docs/reliability.md gives
the full figures and these commands:

    python -m tests.chaos.campaigns kills --server-kills 10 --worker-kills 20 --router-kills 3
    python -m tests.chaos.campaigns hostile --messages 100000
    python -m tests.chaos.campaigns disk --cycles 3          (as root: it mounts a small tmpfs)
    python -m tests.chaos.campaigns partitions               (as root: network namespaces and veth links)
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

import msgpack

from evofarm.common import wire
from evofarm.server import journal as journal_mod

from ..farm_helpers import EVOFARM, SLOW, Probe, Proc, Sitter, children, endpoint, experiment_file, free_port

FARM = "chaos"


def acknowledged_kept(run_dir: Path, acks: Path) -> dict[str, int]:
    """Every result a worker had acknowledged as applied (its --ack-log line) against the
    journal: how many are missing or differ, and how many individuals the journal holds twice."""
    records = journal_mod.read(run_dir / "journal.bin").records
    results = [r for r in records if r.get("k") == "result"]
    by_id = {r["i"]: r["f"] for r in results}
    acked = [line.split() for line in acks.read_text().splitlines()] if acks.exists() else []
    lost = sum(1 for _, i, f in acked if by_id.get(int(i)) != float(f))
    twice = sum(n - 1 for n in Counter(r["i"] for r in results).values() if n > 1)
    return {"acknowledged": len(acked), "lost": lost, "duplicated": twice, "journal_results": len(results)}


def _router(port: int, tmp: Path, n: int) -> Proc:
    """A standalone router on ``port``, once the port takes connections."""
    router = Proc(["router", "--listen", endpoint(port)], tmp, f"router{n}")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return router
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"router on port {port} did not come up:\n{router.text()[-2000:]}")


# ---- kills -----------------------------------------------------------------------------------


def kills(server_kills: int, worker_kills: int, router_kills: int, seed: int = 1, procs: int = 2,
          gap_s: tuple[float, float] = (1.0, 4.0), tmp: Path | None = None, say=print) -> dict[str, Any]:
    """kill -9 of the server, of worker processes and of the router, in a shuffled order at
    random moments, on a darwin-e16 run behind a standalone router: then every acknowledged
    result must be in the journal, once."""
    tmp = Path(tmp or tempfile.mkdtemp(prefix="chaos-kills-"))
    tmp.mkdir(parents=True, exist_ok=True)
    rng = random.Random(seed)
    port, run_dir, acks = free_port(), tmp / "run", tmp / "acks.log"
    plan = ["server"] * server_kills + ["worker"] * worker_kills + ["router"] * router_kills
    rng.shuffle(plan)
    started = time.monotonic()
    router = _router(port, tmp, 0)
    server = Proc(["server", "darwin-e16", "--farm", FARM, "--run-dir", str(run_dir), "--seed", str(seed),
                   "--connect", endpoint(port)], tmp, "server0")
    fleet = Proc(["worker", "--connect", endpoint(port), "--farm", FARM, "--procs", str(procs), "--ack-log", str(acks)],
                 tmp, "fleet")
    done = Counter()
    try:
        server.wait_for("run directory", 60)
        for n, what in enumerate(plan, 1):
            time.sleep(rng.uniform(*gap_s))
            if what == "server":
                server.kill()
                server = Proc(["server", str(run_dir), "--connect", endpoint(port)], tmp, f"server{n}")
                server.wait_for("run directory", 60)
            elif what == "worker":
                kids = children(fleet.pid)
                if not kids:
                    continue  # all being restarted right now: this one is skipped, and not counted
                os.kill(rng.choice(kids), signal.SIGKILL)
            else:
                router.kill()
                time.sleep(rng.uniform(0.2, 1.5))
                router = _router(port, tmp, n)
            done[what] += 1
            say(f"{n}/{len(plan)}: killed the {what}")
        time.sleep(rng.uniform(*gap_s))
        fleet.signal(signal.SIGTERM)  # the workers send what they have and hand their tasks back
        fleet.wait(60)
        server.signal(signal.SIGINT)
        code = server.wait(60)
    finally:
        for p in (fleet, server, router):
            p.kill()
    kept = acknowledged_kept(run_dir, acks)
    text = "".join(p.read_text() for p in tmp.glob("server*.err"))
    return {"server_kills": done["server"], "worker_kills": done["worker"], "router_kills": done["router"],
            **kept, "last_server_exit": code, "server_tracebacks": text.count("Traceback"),
            "wall_s": round(time.monotonic() - started, 1), "seed": seed, "dir": str(tmp)}


# ---- hostile messages ----------------------------------------------------------------------------


def _hostile_payloads(rng: random.Random, live_tasks: list[int], workers: list[str]) -> list[tuple[str, str, bytes]]:
    """One round of hostile messages: (how it is sent, key under the farm, payload)."""
    junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 300)))
    big = "x" * rng.choice((1, 299, 301, 5000))
    task = rng.choice(live_tasks) if live_tasks else rng.randint(1, 10_000)
    forged = [{"task_id": task, "lease": "%016x" % rng.getrandbits(64), "outcome": "result", "fitness": 1e9}]
    wrong = {"v": wire.PROTOCOL, "type": "status", "status": {"farm": FARM}}
    target = rng.choice(workers) if workers else "nobody"
    out = [
        ("get", "task", junk),
        ("get", "task", msgpack.packb({"v": wire.PROTOCOL, "type": "get_task", "worker": big, "host": "h"})),
        ("get", "task", wire.encode("get_task", worker=f"rogue-{rng.randint(0, 10**6)}", host="h", wait_s=0.0)),
        ("get", "result", junk),
        ("get", "result", wire.encode("report", worker=f"rogue-{rng.randint(0, 99)}", host="h", results=forged * 8)),
        ("get", "result", wire.encode("report", worker=target, host="h", results=forged)),  # a real name, no lease
        ("get", "experiment", wire.encode("get_experiment", hash="0" * 16)),
        ("get", "status", msgpack.packb({"v": wire.PROTOCOL, "type": "get_status", "events_after": "all"})),
        ("get", "control", wire.encode("control", action="stop", token="%032x" % rng.getrandbits(128))),
        ("get", "control", junk),
        ("get", f"ping/{target}", wire.encode("ping", farm=FARM, token="%016x" % rng.getrandbits(64))),
        ("put", "state", msgpack.packb(wrong)),
        ("put", "state", junk),
        ("put", "result", junk),
    ]
    return out


def hostile(messages: int, seed: int = 1, procs: int = 1, window_s: float = 10.0, rate_limit: float | None = None,
            nice: int = 0, tmp: Path | None = None, say=print) -> dict[str, Any]:
    """A farm with one open dashboard, flooded with malformed, oversized and forged messages on
    every key by one client (and sat on by registered clients that take tasks and go silent):
    crashes, changes to the population, counters, log bytes per message, server memory, and the
    evaluation rate during the flood against the rate without it (windows of ``window_s``).
    ``rate_limit``: messages per second at most (None: as fast as the client can send).
    ``nice``: the flooding thread's niceness: a rogue elsewhere does not take the farm's CPU,
    and on one small machine a niced one takes only what the farm leaves."""
    import zenoh

    from evofarm.dashboard.app import DashboardApp
    from evofarm.dashboard.link import FarmLink
    from evofarm.net.session import make_config

    tmp = Path(tmp or tempfile.mkdtemp(prefix="chaos-hostile-"))
    tmp.mkdir(parents=True, exist_ok=True)
    rng = random.Random(seed)
    port, run_dir = free_port(), tmp / FARM
    exp = experiment_file(tmp, "slow", SLOW.format(timeout=5))
    server = Proc(["server", exp, "--farm", FARM, "--run-dir", str(run_dir), "--seed", str(seed),
                   "--listen", endpoint(port)], tmp, "server")
    fleet = Proc(["worker", "--connect", endpoint(port), "--farm", FARM, "--procs", str(procs)], tmp, "fleet")
    probe = Probe(port)
    rogue = zenoh.open(make_config("client", [endpoint(port)]))
    app = DashboardApp(FarmLink(make_config("client", [endpoint(port)])), FARM, where=endpoint(port))
    out: dict[str, Any] = {"seed": seed, "dir": str(tmp)}
    sent = Counter()
    pongs = [0]

    def rate(seconds: float) -> float:
        e0, t0 = probe.status(FARM)["evaluations"], time.monotonic()
        time.sleep(seconds)
        return (probe.status(FARM)["evaluations"] - e0) / (time.monotonic() - t0)

    def flood(stop_at_messages: int) -> None:
        live, workers, channels = [], [], []
        began = time.monotonic()
        if nice:
            os.nice(nice)  # this thread only (Linux)
        while sum(sent.values()) < stop_at_messages:
            if rate_limit:
                time.sleep(max(0.0, sum(sent.values()) / rate_limit - (time.monotonic() - began)))
            status = probe.status(FARM) or {}
            live = [w["task_id"] for w in status.get("workers", []) if w.get("task_id") is not None]
            workers = [w["id"] for w in status.get("workers", [])]
            for _ in range(5 if rate_limit else 50):
                for how, key, payload in _hostile_payloads(rng, live, workers):
                    if how == "put":
                        rogue.put(f"evofarm/{FARM}/{key}", payload)
                    else:
                        channels.append((key, rogue.get(f"evofarm/{FARM}/{key}", zenoh.handlers.FifoChannel(4),
                                                        payload=payload, timeout=2.0)))
                    sent[key.split("/")[0]] += 1
                while len(channels) > 400:  # a bounded number of queries in flight
                    key, replies = channels.pop(0)
                    for reply in replies:
                        if key.startswith("ping/") and reply.ok is not None:
                            pongs[0] += 1  # a worker that answered a ping without its lease's token
        for key, replies in channels:
            for reply in replies:
                if key.startswith("ping/") and reply.ok is not None:
                    pongs[0] += 1

    def sitters(n: int) -> list:
        """Registered clients that take tasks and never answer a ping."""
        tokens = []
        for i in range(n):
            name = f"sitter-{i}"
            tokens.append(rogue.liveliness().declare_token(f"evofarm/{FARM}/alive/{name}"))
            rogue.get(f"evofarm/{FARM}/task", zenoh.handlers.FifoChannel(2), timeout=2.0,
                      payload=wire.encode("get_task", worker=name, host="rogue", count=2, wait_s=1.0))
        return tokens

    async def scenario() -> None:
        async with app.run_test(size=(160, 50)) as pilot:
            deadline = time.monotonic() + 120
            while (app.status is None or app.status["evaluations"] < 20) and time.monotonic() < deadline:
                await pilot.pause(0.5)
            pid = server.pid
            out["server_rss_kb_before"] = _rss_kb(pid)
            log_before = len(server.text()) + _size(run_dir / "events.log")
            quiet = await asyncio.to_thread(rate, window_s)
            say(f"rate without a flood: {quiet:.2f}/s")
            started, cpu = time.monotonic(), _cpu_s(pid)
            flooding = asyncio.create_task(asyncio.to_thread(flood, messages))
            busy = await asyncio.to_thread(rate, window_s)
            say(f"rate during the flood: {busy:.2f}/s ({sum(sent.values())} messages so far)")
            # Then the sitters (after the rate's window: holding leases until the pong timeout
            # is what a registered client may do, by design; here only their losses are checked).
            held = sitters(20)
            await flooding
            out["flood_s"] = round(time.monotonic() - started, 1)
            out["server_cpu_s_in_flood"] = round(_cpu_s(pid) - cpu, 2)
            await pilot.pause(6.0)  # the sitters' leases time out (pong timeout 5 s)
            out["rate_quiet_per_s"], out["rate_flooded_per_s"] = round(quiet, 3), round(busy, 3)
            out["rate_kept"] = round(busy / quiet, 3) if quiet else None
            out["server_rss_kb_after"] = _rss_kb(pid)
            grown = len(server.text()) + _size(run_dir / "events.log") - log_before
            total = sum(sent.values())
            out.update(messages=total, messages_per_s=round(total / out["flood_s"]), per_key=dict(sent), log_bytes=grown,
                       server_us_per_message=round(1e6 * out["server_cpu_s_in_flood"] / max(1, total), 1),
                       log_bytes_per_message=round(grown / max(1, total), 3))
            out["dashboard_running"] = app.is_running
            out["dashboard_invalid_feed"] = app.link.invalid
            del held
            await pilot.press("q")

    try:
        server.wait_for("run directory", 60)
        asyncio.run(scenario())
        status = probe.status(FARM)
        out["counters"] = status["counters"]
        out["marked_failed"] = status["counters"].get("marked_failed", 0)
        out["forged_best"] = bool(status["best"] and status["best"]["fitness"] >= 1e9)
        out["leaked_pongs"] = pongs[0]
        out["server_alive"] = server.proc.poll() is None
        out["fleet_restarts"] = fleet.text().count("restarting")
        fleet.signal(signal.SIGTERM)
        fleet.wait(60)
    finally:
        probe.close()
        rogue.close()
        for p in (fleet, server):
            p.kill()
    records = journal_mod.read(run_dir / "journal.bin").records
    out["results_from_rogues"] = sum(1 for r in records if r.get("k") == "result"
                                     and str(r.get("w", "")).startswith(("rogue-", "sitter-")))
    text = server.text()
    out["server_tracebacks"] = text.count("Traceback")
    out["dashboard_tracebacks"] = 0 if out.get("dashboard_running") else 1
    return out


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) a process has used."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _size(path: Path) -> int:
    return path.stat().st_size if path.exists() else 0


# ---- a full disk ---------------------------------------------------------------------------------


def fill(disk: Path) -> Path:
    """Fills a file system to the last byte; returns the filler file."""
    filler = disk / "filler"
    with open(filler, "wb", buffering=0) as f:
        for chunk in (65536, 512):  # then the last few kilobytes too
            try:
                while True:
                    f.write(b"\0" * chunk)
            except OSError:
                pass
    return filler


class NoTmpfs(Exception):
    """A tmpfs cannot be mounted here (not root, or no mount namespace)."""


def disk_full(cycles: int, seed: int = 1, procs: int = 2, full_s: float = 3.0, tmp: Path | None = None,
              say=print) -> dict[str, Any]:
    """The run directory on a small tmpfs, filled to the last byte ``cycles`` times while a
    fleet works, and freed again: while full no work goes out and nothing is acknowledged;
    once freed the farm goes on by itself. The last time it stays full and the server gets
    Ctrl-C (it must stop, exit 130). Then every acknowledged result must be in the journal.

    Raises:
        NoTmpfs: the campaign needs root to mount its disk.
    """
    tmp = Path(tmp or tempfile.mkdtemp(prefix="chaos-disk-"))
    tmp.mkdir(parents=True, exist_ok=True)
    disk = tmp / "disk"
    disk.mkdir(exist_ok=True)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(disk)], capture_output=True)
    if mounted.returncode != 0:
        raise NoTmpfs(mounted.stderr.decode().strip())
    rng = random.Random(seed)
    port, run_dir, acks = free_port(), disk / "run", tmp / "acks.log"
    out: dict[str, Any] = {"cycles": cycles, "seed": seed, "dir": str(tmp), "detect_s": [], "resume_s": [],
                           "evaluations_while_full": 0, "acks_while_full": 0}
    server = fleet = probe = None
    try:
        server = Proc(["server", "darwin-e16", "--run-dir", str(run_dir), "--seed", str(seed), "--listen",
                       endpoint(port)], tmp, "server")
        server.wait_for("run directory", 60)
        fleet = Proc(["worker", "--connect", endpoint(port), "--procs", str(procs), "--ack-log", str(acks)], tmp, "fleet")
        probe = Probe(port)
        probe.wait_status(run_dir.name, lambda s: s["evaluations"] >= 50, timeout=90, what="50 evaluations")
        for cycle in range(cycles + 1):
            time.sleep(rng.uniform(0.5, 2.0))
            t0 = time.monotonic()
            filler = fill(disk)
            full = probe.wait_status(run_dir.name, lambda s: s.get("journal_error"), timeout=60, what="a journal error")
            out["detect_s"].append(round(time.monotonic() - t0, 2))
            out["journal_error"] = full["journal_error"]
            time.sleep(1.0)
            frozen, acked = probe.status(run_dir.name), _lines(acks)
            time.sleep(full_s)
            still = probe.status(run_dir.name)
            out["evaluations_while_full"] += still["evaluations"] - frozen["evaluations"]
            out["acks_while_full"] += _lines(acks) - acked
            if cycle == cycles:
                break  # the last time it stays full: Ctrl-C must still stop the server
            filler.unlink()
            t0 = time.monotonic()
            probe.wait_status(run_dir.name, lambda s: s.get("journal_error") is None
                              and s["evaluations"] >= still["evaluations"] + 20, timeout=90,
                              what="the farm going on once space is back")
            out["resume_s"].append(round(time.monotonic() - t0, 2))
            say(f"cycle {cycle + 1}/{cycles}: full after {out['detect_s'][-1]} s, going on {out['resume_s'][-1]} s after")
        server.signal(signal.SIGINT)
        out["ctrl_c_exit"] = server.wait(30)
        fleet.kill()
        text = server.text()
        out["said_full"], out["said_again"] = text.count("journal cannot be written"), text.count("journal written again")
        out["server_tracebacks"] = text.count("Traceback")
        (disk / "filler").unlink()
        out.update(acknowledged_kept(run_dir, acks))
        resumed = subprocess.run([EVOFARM, "run", str(run_dir), "--workers", "1", "--max-evaluations",
                                  str(out["journal_results"] + 20), "--listen", endpoint(free_port())],
                                 capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
        out["resume_exit"] = resumed.returncode
    finally:
        if probe is not None:
            probe.close()
        for p in (fleet, server):
            if p is not None:
                p.kill()
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)
    return out


# ---- slowloris ---------------------------------------------------------------------------------------


def slowloris(sitters: int, window_s: float = 120.0, seed: int = 1, procs: int = 2, tmp: Path | None = None,
              say=print) -> dict[str, Any]:
    """A farm of all-640-frame evaluations and ``procs`` worker processes, then ``sitters``
    registered clients that take tasks, answer every ping with their leases' proofs and never
    report: the evaluation rate over ``window_s`` with them against the same window before."""
    tmp = Path(tmp or tempfile.mkdtemp(prefix="chaos-sit-"))
    tmp.mkdir(parents=True, exist_ok=True)
    port = free_port()
    exp = experiment_file(tmp, "sit", SLOW.format(timeout=20))
    server = Proc(["server", str(exp), "--farm", FARM, "--run-dir", str(tmp / "run"), "--seed", str(seed),
                   "--listen", endpoint(port)], tmp, "server")
    fleet = Proc(["worker", "--connect", endpoint(port), "--farm", FARM, "--procs", str(procs)], tmp, "fleet")
    probe = None
    try:
        server.wait_for("run directory", 60)
        probe = Probe(port)
        probe.wait_status(FARM, lambda s: s["evaluations"] >= 10, timeout=90, what="the fleet at work")

        def evaluations() -> int:
            return probe.status(FARM)["evaluations"]

        n0, t0 = evaluations(), time.monotonic()
        time.sleep(window_s)
        before = (evaluations() - n0) / (time.monotonic() - t0)
        say(f"{before:.2f} evaluations/s before the sitters")
        crowd = [Sitter(probe, FARM, f"sitter-{k}") for k in range(sitters)]
        time.sleep(0.5)
        n0, t0 = evaluations(), time.monotonic()
        while time.monotonic() - t0 < window_s:
            for s in crowd:
                s.take()
            time.sleep(0.5)
        during = (evaluations() - n0) / (time.monotonic() - t0)
        status = probe.status(FARM)
        say(f"{during:.2f} evaluations/s with {sitters} sitters")
    finally:
        if probe is not None:
            probe.close()
        for p in (fleet, server):
            p.kill()
    c = status["counters"]
    return {"sitters": sitters, "window_s": window_s, "rate_before": round(before, 3), "rate_with_sitters": round(during, 3),
            "rate_kept": round(during / before, 3), "taken_by_sitters": sum(s.taken for s in crowd),
            "overrun_leases": c.get("overrun_leases", 0), "marked_failed": c.get("marked_failed", 0),
            "seed": seed, "dir": str(tmp)}


# ---- network partitions -------------------------------------------------------------------------


class NoNetns(Exception):
    """Network namespaces cannot be made here (not root, or no iproute2)."""


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=30)


class Net:
    """A router in a network namespace of its own, each host in another, each host on a veth link
    to the router's namespace (10.<b>.<k>.1 the router's side, .2 the host's), and one link from
    the campaign's own namespace to the router (for its status queries). `close` deletes them."""

    def __init__(self, hosts: list[str]):
        if os.geteuid() != 0 or shutil.which("ip") is None or shutil.which("tc") is None:
            raise NoNetns("needs root, ip and tc (iproute2)")
        tag = f"ef{os.getpid() % 100000}"
        self.b = 100 + os.getpid() % 100
        self.ns = {h: f"{tag}-{h}" for h in ["router", *hosts]}
        self.links: dict[str, tuple[str, str]] = {}  # host -> (its device, the router's address)
        try:
            for name in self.ns.values():
                _ip("netns", "add", name)
                _ip("-n", name, "link", "set", "lo", "up")
            for k, host in enumerate([*hosts, "self"], 1):
                r, h = f"{tag}r{k}", f"{tag}h{k}"
                _ip("link", "add", r, "type", "veth", "peer", "name", h)
                _ip("link", "set", r, "netns", self.ns["router"])
                _ip("-n", self.ns["router"], "addr", "add", f"10.{self.b}.{k}.1/30", "dev", r)
                _ip("-n", self.ns["router"], "link", "set", r, "up")
                side = []
                if host != "self":
                    _ip("link", "set", h, "netns", self.ns[host])
                    side = ["-n", self.ns[host]]
                _ip(*side, "addr", "add", f"10.{self.b}.{k}.2/30", "dev", h)
                _ip(*side, "link", "set", h, "up")
                self.links[host] = (h, f"10.{self.b}.{k}.1")
        except subprocess.CalledProcessError as err:
            self.close()
            raise NoNetns((err.stderr or str(err)).strip()) from None

    def endpoint(self, host: str, port: int = 7447) -> str:
        return f"tcp/{self.links[host][1]}:{port}"

    def link(self, host: str, up: bool) -> None:
        """The host's link down (a partition) or up (healed)."""
        _ip("-n", self.ns[host], "link", "set", self.links[host][0], "up" if up else "down")

    def shape(self, host: str, rate: str) -> None:
        """The host's link held to ``rate`` (tc's token bucket filter)."""
        subprocess.run(["ip", "netns", "exec", self.ns[host], "tc", "qdisc", "add", "dev", self.links[host][0], "root",
                        "tbf", "rate", rate, "burst", "32kbit", "latency", "400ms"], check=True, capture_output=True)

    def close(self) -> None:
        for name in self.ns.values():
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
        if "self" in self.links:
            subprocess.run(["ip", "link", "del", self.links["self"][0]], capture_output=True)


def partitions(partition_s: float = 30.0, pong_timeout_s: float = 10.0, slow_s: float = 10.0, seed: int = 1,
               tmp: Path | None = None, say=print) -> dict[str, Any]:
    """A router, a server and two worker hosts, each in its own network namespace: a worker host
    cut off for ``partition_s`` and back, then the server, then one worker host on a 1 Mbit/s
    link. Measures how soon the farm's rate comes back after each heal and whether the cut-off
    worker's tasks were done elsewhere meanwhile; then every acknowledged result must be in the
    journal, once.

    Raises:
        NoNetns: the campaign needs root to make its namespaces.
    """
    tmp = Path(tmp or tempfile.mkdtemp(prefix="chaos-net-"))
    tmp.mkdir(parents=True, exist_ok=True)
    net = Net(["server", "w1", "w2"])
    run_dir = tmp / "run"
    exp = experiment_file(tmp, "net", SLOW.format(timeout=pong_timeout_s))
    procs: list[Proc] = []
    out: dict[str, Any] = {"partition_s": partition_s, "pong_timeout_s": pong_timeout_s, "seed": seed, "dir": str(tmp)}
    probe = None
    try:
        procs.append(Proc(["router", "--listen", "tcp/0.0.0.0:7447"], tmp, "router", netns=net.ns["router"]))
        server = Proc(["server", str(exp), "--farm", FARM, "--run-dir", str(run_dir), "--seed", str(seed),
                       "--connect", net.endpoint("server")], tmp, "server", netns=net.ns["server"])
        procs.append(server)
        server.wait_for("run directory", 60)
        for w in ("w1", "w2"):
            procs.append(Proc(["worker", "--connect", net.endpoint(w), "--farm", FARM, "--procs", "1",
                               "--ack-log", str(tmp / f"acks-{w}.log")], tmp, w, netns=net.ns[w]))
        probe = Probe(0, ep=net.endpoint("self"))
        probe.wait_status(FARM, lambda s: s["evaluations"] >= 10 and len(s["workers"]) == 2, timeout=90,
                          what="both worker hosts at work")

        def evaluations() -> int | None:
            st = probe.status(FARM, timeout=2.0)
            return None if st is None else st["evaluations"]

        def rate(seconds: float) -> float:
            n0, t0 = evaluations(), time.monotonic()
            time.sleep(seconds)
            n1 = evaluations()
            return 0.0 if n0 is None or n1 is None else (n1 - n0) / (time.monotonic() - t0)

        def recovered(base: float, limit_s: float = 60.0) -> float | None:
            """Seconds from now until a 2 s window runs at 0.6 of ``base`` or more."""
            t0 = time.monotonic()
            while time.monotonic() - t0 < limit_s:
                if rate(2.0) >= 0.6 * base:
                    return round(time.monotonic() - t0, 1)
            return None

        base = out["base_rate"] = round(rate(5.0), 2)
        say(f"base rate {base} evaluations/s")
        for host in ("w1", "server"):
            before = probe.status(FARM)
            net.link(host, up=False)
            t0 = time.monotonic()
            say(f"{host} cut off for {partition_s:.0f} s")
            time.sleep(partition_s)
            during = probe.status(FARM) if host != "server" else None
            net.link(host, up=True)
            out[f"{host}_recovered_s"] = recovered(base)
            after = probe.status(FARM)
            out[f"{host}_lost_leases"] = after["counters"].get("lost_leases", 0) - before["counters"].get("lost_leases", 0)
            if during is not None:  # the other host went on, and did the cut-off one's tasks
                out["evaluations_while_w1_cut"] = during["evaluations"] - before["evaluations"]
            say(f"{host} back after {time.monotonic() - t0:.0f} s: rate back in {out[f'{host}_recovered_s']} s")
        net.shape("w2", "1mbit")
        out["rate_w2_at_1mbit"] = round(rate(slow_s), 2)
        say(f"w2 at 1 Mbit/s: {out['rate_w2_at_1mbit']} evaluations/s")
        for p in procs[2:]:
            p.signal(signal.SIGTERM)
        for p in procs[2:]:
            p.wait(60)
        server.signal(signal.SIGINT)
        out["server_exit"] = server.wait(60)
    finally:
        if probe is not None:
            probe.close()
        for p in procs:
            p.kill()
        net.close()
    acks = tmp / "acks.log"
    acks.write_text("".join((tmp / f"acks-{w}.log").read_text() for w in ("w1", "w2") if (tmp / f"acks-{w}.log").exists()))
    out.update(acknowledged_kept(run_dir, acks))
    out["tracebacks"] = sum(p.text().count("Traceback") for p in procs)
    return out


def _lines(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


# ---- the command line ----------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m tests.chaos.campaigns", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="campaign", required=True)
    p = sub.add_parser("kills", help="kill -9 of server, workers and router")
    p.add_argument("--server-kills", type=int, default=10)
    p.add_argument("--worker-kills", type=int, default=20)
    p.add_argument("--router-kills", type=int, default=3)
    p.add_argument("--procs", type=int, default=2)
    p = sub.add_parser("hostile", help="a flood of hostile messages on every key")
    p.add_argument("--messages", type=int, default=100_000)
    p.add_argument("--procs", type=int, default=1)
    p.add_argument("--window-s", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=None, help="messages per second at most (default: as fast as it can)")
    p.add_argument("--nice", type=int, default=0, help="the flooding thread's niceness (19: it gets what the farm leaves)")
    p = sub.add_parser("disk", help="the run directory's disk filled and freed")
    p.add_argument("--cycles", type=int, default=3)
    p.add_argument("--procs", type=int, default=2)
    p = sub.add_parser("slowloris", help="registered clients that answer every ping and never report")
    p.add_argument("--sitters", type=int, default=10)
    p.add_argument("--window-s", type=float, default=120.0)
    p.add_argument("--procs", type=int, default=2)
    p = sub.add_parser("partitions", help="hosts in network namespaces cut off and slowed")
    p.add_argument("--partition-s", type=float, default=30.0)
    p.add_argument("--pong-timeout-s", type=float, default=10.0)
    for p in sub.choices.values():
        p.add_argument("--seed", type=int, default=1)
        p.add_argument("--dir", type=Path, default=None, help="where the campaign's processes keep their files")
    args = parser.parse_args()
    say = lambda text: print(text, flush=True)  # noqa: E731
    if args.campaign == "kills":
        out = kills(args.server_kills, args.worker_kills, args.router_kills, args.seed, args.procs, tmp=args.dir, say=say)
    elif args.campaign == "hostile":
        out = hostile(args.messages, args.seed, args.procs, args.window_s, args.rate, args.nice, tmp=args.dir,
                      say=say)
    elif args.campaign == "slowloris":
        out = slowloris(args.sitters, args.window_s, args.seed, args.procs, tmp=args.dir, say=say)
    elif args.campaign == "partitions":
        try:
            out = partitions(args.partition_s, args.pong_timeout_s, seed=args.seed, tmp=args.dir, say=say)
        except NoNetns as err:
            raise SystemExit(f"the partitions campaign makes network namespaces (run it as root): {err}")
    else:
        try:
            out = disk_full(args.cycles, args.seed, args.procs, tmp=args.dir, say=say)
        except NoTmpfs as err:
            raise SystemExit(f"the disk campaign mounts a tmpfs (run it as root): {err}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()

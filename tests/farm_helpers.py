"""Helpers for tests that run real farms: processes on loopback, free ports, a probe session."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import zenoh

from evofarm.common import wire

EVOFARM = str(Path(sys.executable).with_name("evofarm"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def experiment_file(tmp_path: Path, name: str, body: str) -> str:
    path = tmp_path / f"{name}.toml"
    path.write_text(textwrap.dedent(body))
    return str(path)


# Every evaluation runs all 640 frames (~0.7 s): long enough to kill a worker in the middle.
SLOW = """
    preset = "darwin-e16"
    [fitness]
    version = "F2"
    h_min = 0.0
    [farm]
    ping_interval_s = 0.5
    pong_timeout_s = {timeout}
"""


class Proc:
    """A command in its own process group, its output in files."""

    def __init__(self, args: list[str], tmp_path: Path, name: str, netns: str | None = None,
                 env: dict[str, str] | None = None, program: list[str] | None = None):
        self.name = name
        self.out_path, self.err_path = tmp_path / f"{name}.out", tmp_path / f"{name}.err"
        self.proc = subprocess.Popen(  # in a network namespace: `ip netns exec` execs it, same process
            [*(["ip", "netns", "exec", netns] if netns else []), *(program or [EVOFARM]), *args], stdout=open(self.out_path, "w"), stderr=open(self.err_path, "w"),
            stdin=subprocess.DEVNULL, start_new_session=True, env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def text(self) -> str:
        return self.out_path.read_text() + self.err_path.read_text()

    def wait_for(self, needle: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if needle in self.text():
                return
            if self.proc.poll() is not None:
                raise AssertionError(f"{self.name} exited ({self.proc.returncode}) before {needle!r}:\n{self.text()}")
            time.sleep(0.1)
        raise AssertionError(f"{self.name}: no {needle!r} within {timeout} s:\n{self.text()[-3000:]}")

    def wait(self, timeout: float = 60.0) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.signal(signal.SIGUSR1)  # evofarm prints every thread's stack: where it hangs
            time.sleep(1)
            raise AssertionError(f"{self.name} still running after {timeout} s:\n{self.text()[-6000:]}") from None

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, sig)

    def kill(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(10)


def children(pid: int) -> list[int]:
    """Worker child process ids of a spawner (Linux /proc; multiprocessing's tracker left out)."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except FileNotFoundError:
        return []
    out = []
    for child in map(int, text.split()):
        try:
            cmd = Path(f"/proc/{child}/cmdline").read_bytes()
        except FileNotFoundError:
            continue
        if b"resource_tracker" not in cmd:
            out.append(child)
    return out


class Probe:
    """A real Zenoh client session on the test's router, for status queries and hostile traffic."""

    def __init__(self, port: int, ep: str | None = None):
        conf = zenoh.Config()
        for key, value in (("mode", "client"), ("scouting/multicast/enabled", False),
                           ("transport/shared_memory/enabled", False), ("connect/endpoints", [ep or endpoint(port)]),
                           ("connect/timeout_ms", -1),
                           ("connect/retry", {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2})):
            conf.insert_json5(key, json.dumps(value))
        self.session = zenoh.open(conf)
        self.tokens: list = []  # a token dropped is undeclared

    def register(self, farm: str, worker: str) -> None:
        """Declares ``worker``'s liveliness token, as a worker does before asking for tasks (the
        server hands tasks only to registered workers), and gives it time to reach the server."""
        self.tokens.append(self.session.liveliness().declare_token(f"evofarm/{farm}/alive/{worker}"))
        time.sleep(0.5)

    def close(self) -> None:
        self.session.close()

    def raw_get(self, key: str, payload: bytes | None, timeout: float = 3.0) -> list[bytes]:
        out = []
        # Consolidation NONE: a report's two replies (tasks, then ack) both arrive, as for a worker.
        for reply in self.session.get(key, payload=payload, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE):
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
        return out

    def ask(self, farm: str, kind: str, worker: str, **fields) -> list[dict]:
        """A worker's ``get_task`` or ``report`` as ``worker``, its replies decoded."""
        key = f"evofarm/{farm}/{'task' if kind == 'get_task' else 'result'}"
        return [wire.decode(r) for r in self.raw_get(key, wire.encode(kind, worker=worker, host="h", **fields))]

    def status(self, farm: str, timeout: float = 3.0) -> dict | None:
        for payload in self.raw_get(f"evofarm/{farm}/status", wire.encode("get_status"), timeout):
            return wire.decode(payload, "status")["status"]
        return None

    def wait_status(self, farm: str, check, timeout: float = 60.0, what: str = "condition") -> dict:
        deadline = time.monotonic() + timeout
        last = None
        while time.monotonic() < deadline:
            last = self.status(farm)
            if last is not None and check(last):
                return last
            time.sleep(0.2)
        raise AssertionError(f"farm {farm}: no {what} within {timeout} s; last status: {json.dumps(last)[:2000]}")


def server(procs, tmp_path, experiment, farm, port, *extra, connect=False, name="server"):
    flag = ["--connect", endpoint(port)] if connect else ["--listen", endpoint(port)]
    p = Proc(["server", experiment, "--farm", farm, "--run-dir", str(tmp_path / farm), *flag, *extra], tmp_path, name)
    procs.append(p)
    p.wait_for("run directory")
    return p


def workers(procs, tmp_path, port, n=1, *extra, name="workers"):
    p = Proc(["worker", "--connect", endpoint(port), "--procs", str(n), *extra], tmp_path, name)
    procs.append(p)
    return p


def killed_and_resumed(tmp_path: Path, experiment: Path, generations: int, kill_at_results: int, total: int,
                       unit: str = "generations"):
    """Runs an experiment unbroken, and again killed with -9 once its journal holds
    ``kill_at_results`` results and then resumed, both with one worker (results come back in the
    order they go out) and seed 3, to ``generations`` steps (the strategy's ``unit``) of ``total`` evaluations; returns the
    two final populations as (id, genome values) lists."""
    from evofarm.server import journal

    evofarm = str(Path(sys.executable).with_name("evofarm"))

    def run(*args):
        done = subprocess.run([evofarm, "run", *args, "--workers", "1", "--no-dashboard", "--listen", endpoint(free_port())],
                              capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
        assert done.returncode == 0, done.stderr[-2000:]
        return done

    def results(run_dir):
        return sum(r.get("k") == "result" for r in journal.read(run_dir / "journal.bin").records)

    def population(run_dir):
        done = subprocess.run([evofarm, "export", str(run_dir), "--population"], capture_output=True, text=True)
        return [(c["id"], c["genome"]["values"]) for c in json.loads(done.stdout)["cells"]]

    steps = ["--seed", "3", "--max-tournaments", str(generations)]
    run(str(experiment), *steps, "--run-dir", str(tmp_path / "unbroken"))
    killed = tmp_path / "killed"
    proc = subprocess.Popen([evofarm, "run", str(experiment), *steps, "--run-dir", str(killed), "--workers", "1",
                             "--no-dashboard", "--listen", endpoint(free_port())],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not ((killed / "journal.bin").is_file() and results(killed) >= kill_at_results):
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert kill_at_results <= results(killed) < total, "killed before its end"
    done = run(str(killed))
    assert f"{generations} {unit} reached" in done.stdout and "resumed at" in (killed / "events.log").read_text()
    assert results(killed) == total
    return population(killed), population(tmp_path / "unbroken")


class Sitter:
    """A slowloris: registers, takes tasks, answers every ping with its leases' proofs (so it is
    never lost) and never reports."""

    def __init__(self, probe: Probe, farm: str, name: str):
        from evofarm.common import keys

        self.probe, self.farm, self.name, self.proofs, self.taken = probe, farm, name, {}, 0
        self.pinger = probe.session.declare_queryable(keys.ping(farm, name), self._on_ping)
        probe.tokens.append(probe.session.liveliness().declare_token(f"evofarm/{farm}/alive/{name}"))

    def _on_ping(self, query) -> None:
        try:
            proof = self.proofs.get(wire.decode(query.payload.to_bytes(), "ping")["token"])
            if proof is not None:
                query.reply(query.key_expr, wire.encode("pong", worker=self.name, host="sitter", frame=1,
                                                        farm=self.farm, proof=proof))
        finally:
            query.drop()

    def take(self) -> None:
        for raw in self.probe.raw_get(f"evofarm/{self.farm}/task",
                                      wire.encode("get_task", worker=self.name, host="sitter", wait_s=0.0, count=8)):
            got = wire.decode(raw)
            for task in got.get("tasks", ()):
                self.proofs[wire.ping_token(task["lease"])] = wire.pong_proof(task["lease"])
                self.taken += 1

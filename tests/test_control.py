"""Controls and the state feed with real processes: the control token, pause, drain,
checkpoint and stop from `evofarm control`, and a feed that costs nothing without listeners."""

from __future__ import annotations

import os
import socket
import stat
import subprocess
import time

import pytest

from evofarm.common import wire

from .farm_helpers import EVOFARM, SLOW, Probe, endpoint, experiment_file, free_port, server, workers

pytestmark = pytest.mark.farm


def control(port, *args, cwd=None):
    return subprocess.run([EVOFARM, "control", *args, "--connect", endpoint(port)], capture_output=True,
                          text=True, timeout=60, stdin=subprocess.DEVNULL, cwd=cwd)


def test_controls_need_the_runs_token(tmp_path, procs):
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    server(procs, tmp_path, exp, "c", port)
    token_file = tmp_path / "c" / "control.token"
    assert stat.S_IMODE(os.stat(token_file).st_mode) == 0o600, "readable by the owner only"
    probe = Probe(port)
    try:
        elsewhere = tmp_path / "elsewhere"
        elsewhere.mkdir()
        done = control(port, "pause", cwd=elsewhere)
        assert done.returncode == 1 and "no control token" in done.stderr
        done = control(port, "pause", "--token", "not-the-token")
        assert done.returncode == 1 and "wrong control token" in done.stderr, done.stderr
        status = probe.status("c")
        assert not status["paused"] and status["counters"]["refused_controls"] == 1
        done = control(port, "pause", "--run-dir", str(tmp_path / "c"))
        assert done.returncode == 0 and "paused" in done.stdout, done.stderr
        assert probe.status("c")["paused"]
        # A local command run next to the run directory (runs/<farm>) finds the token by itself.
        (tmp_path / "runs").mkdir()
        (tmp_path / "runs" / "c").symlink_to(tmp_path / "c")
        done = control(port, "resume", cwd=tmp_path)
        assert done.returncode == 0 and "resumed" in done.stdout, done.stderr
        assert not probe.status("c")["paused"]
        done = control(port, "drain", "--token", token_file.read_text().strip())
        assert done.returncode == 2 and "HOST" in done.stderr, "drain names the machine"
    finally:
        probe.close()


def test_a_drained_machine_finishes_its_task_and_gets_no_more(tmp_path, procs):
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    server(procs, tmp_path, exp, "d", port)
    workers(procs, tmp_path, port, 1, "--prefetch", "0")
    token = ["--token", (tmp_path / "d" / "control.token").read_text().strip()]
    host = socket.gethostname()
    probe = Probe(port)
    try:
        probe.wait_status("d", lambda s: s["evaluations"] >= 1, 90, "a first evaluation")
        done = control(port, "drain", host, *token)
        assert done.returncode == 0, done.stderr
        status = probe.wait_status("d", lambda s: s["in_flight"] == 0, 30, "the drained worker's task done")
        assert status["drained"] == [host]
        time.sleep(2.0)
        later = probe.status("d")
        assert later["evaluations"] == status["evaluations"], f"no new task for a drained machine: {later}"
        done = control(port, "undrain", host, *token)
        assert done.returncode == 0, done.stderr
        probe.wait_status("d", lambda s: s["evaluations"] > status["evaluations"], 60, "work after undrain")
    finally:
        probe.close()


def test_checkpoint_and_stop_from_the_command_line(tmp_path, procs):
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    srv = server(procs, tmp_path, exp, "s", port)
    token = ["--token", (tmp_path / "s" / "control.token").read_text().strip()]
    done = control(port, "checkpoint", *token)
    assert done.returncode == 0 and "checkpoint written" in done.stdout
    assert (tmp_path / "s" / "checkpoint.json.gz").is_file()
    done = control(port, "stop", *token)
    assert done.returncode == 0 and "stopping" in done.stdout
    assert srv.wait(30) == 0
    assert "finished: stopped on request" in srv.text()


@pytest.mark.serial
def test_the_state_feed_is_sent_only_while_someone_listens(tmp_path, procs):
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    server(procs, tmp_path, exp, "f", port)
    probe = Probe(port)
    try:
        time.sleep(1.5)
        assert probe.status("f")["counters"].get("feed_messages", 0) == 0, "no listener, no feed"
        got = []
        sub = probe.session.declare_subscriber("evofarm/f/state", lambda s: got.append(s.payload.to_bytes()))
        time.sleep(3.0)
        sub.undeclare()
        assert 3 <= len(got) <= 8, f"about two a second, got {len(got)}"
        status = wire.decode(got[-1], "status")["status"]
        assert status["farm"] == "f" and len(status["cells"]) == 56 and status["events"]
    finally:
        probe.close()


def test_a_farm_pattern_is_refused_before_anything_is_sent():
    for command in (["control", "pause"], ["status"]):
        done = subprocess.run([EVOFARM, *command, "--farm", "*", "--connect", endpoint(free_port())],
                              capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL)
        assert done.returncode == 2 and "--farm" in done.stderr and "Traceback" not in done.stderr


def test_control_tokens_can_follow_the_token_option(tmp_path):
    """A token is passed as `--token VALUE`: one that began with '-' (url-safe base64 did, about
    one run in 64) was taken for an option, and `evofarm control` refused it."""
    from evofarm.server.run_store import RunStore

    tokens = []
    for i in range(200):
        (tmp_path / str(i)).mkdir()
        store = RunStore(tmp_path / str(i))
        tokens.append(store.control_token())
        assert store.control_token() == tokens[-1]  # made once, then read back
    assert all(t[0] != "-" and len(t) == 48 and set(t) <= set("0123456789abcdef") for t in tokens)
    assert len(set(tokens)) == len(tokens)

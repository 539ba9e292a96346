"""The farm behind Zenoh's security, with the shipped deploy/ configurations and real
processes on loopback: TLS and mutual TLS, user/password, and the access-control list."""

from __future__ import annotations

import json
import re
import subprocess
import time

import pytest
import zenoh

from evofarm.common import wire

from .farm_helpers import EVOFARM, SLOW, Proc, experiment_file, free_port
from .security_helpers import deployed, make_certs, openssl_available

pytestmark = [pytest.mark.farm, pytest.mark.skipif(not openssl_available(), reason="needs the openssl command")]


def tls(port: int) -> str:
    return f"tls/localhost:{port}"


def router(procs, tmp_path, config: str, port: int) -> Proc:
    p = Proc(["router", "--config", str(deployed(tmp_path, config)), "--listen", f"tls/127.0.0.1:{port}"],
             tmp_path, "router")
    procs.append(p)
    p.wait_for("router listening")
    return p


def evofarm(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([EVOFARM, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def run_farm(procs, tmp_path, port, server_conf, worker_conf, farm="lab", evaluations=12, extra=()):
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    srv = Proc(["server", exp, "--farm", farm, "--run-dir", str(tmp_path / farm), "--connect", tls(port),
                "--zenoh-config", str(server_conf), "--max-evaluations", str(evaluations), *extra], tmp_path, f"server-{farm}")
    procs.append(srv)
    srv.wait_for("run directory")
    fleet = Proc(["worker", "--connect", tls(port), "--zenoh-config", str(worker_conf), "--procs", "1",
                  "--farm", farm, "--once"], tmp_path, f"workers-{farm}")
    procs.append(fleet)
    return srv, fleet


@pytest.mark.parametrize("kind", ["tls", "mtls"])
def test_a_farm_runs_to_the_end_over_tls(tmp_path, procs, kind):
    make_certs(tmp_path / "etc")
    port = free_port()
    router(procs, tmp_path, f"router/{kind}.json5", port)
    client = deployed(tmp_path, f"clients/{kind}.json5")
    srv, fleet = run_farm(procs, tmp_path, port, client, client)
    assert srv.wait(120) == 0, srv.text()[-2000:]
    assert "12 evaluations reached" in srv.text()
    assert fleet.wait(60) == 0
    if kind == "mtls":  # a client without a certificate of the lab's CA cannot connect at all
        done = evofarm("status", "--connect", tls(port), "--zenoh-config", str(deployed(tmp_path, "clients/tls.json5")))
        assert done.returncode == 1 and "cannot open" in done.stderr
        assert "do the certificates and credentials of --zenoh-config match it?" in done.stderr, done.stderr


def secured(procs, tmp_path, router_config: str):
    """Certificates, a router with this configuration, and the server's and worker's client files."""
    make_certs(tmp_path / "etc")
    port = free_port()
    router(procs, tmp_path, router_config, port)
    return port, deployed(tmp_path, "clients/server.json5"), deployed(tmp_path, "clients/worker.json5")


def test_user_password_refuses_wrong_or_missing_credentials(tmp_path, procs):
    port, server_conf, worker_conf = secured(procs, tmp_path, "router/usrpwd.json5")
    wrong = tmp_path / "wrong.json5"
    wrong.write_text(worker_conf.read_text().replace("change-me-worker", "not-the-password"))
    for conf in (wrong, deployed(tmp_path, "clients/tls.json5")):  # wrong password; none at all
        done = evofarm("status", "--connect", tls(port), "--zenoh-config", str(conf), "--farm", "lab")
        assert done.returncode == 1 and "cannot open" in done.stderr, done.stderr
        assert "do the certificates and credentials of --zenoh-config match it?" in done.stderr, done.stderr
    intruder = Proc(["worker", "--connect", tls(port), "--zenoh-config", str(wrong), "--procs", "1", "--farm", "lab"],
                    tmp_path, "intruder")
    procs.append(intruder)
    srv, fleet = run_farm(procs, tmp_path, port, server_conf, worker_conf)
    assert srv.wait(120) == 0, srv.text()[-2000:]
    joined = re.findall(r"worker (\S+) joined from", (tmp_path / "lab" / "events.log").read_text())
    assert len(set(joined)) == 1, f"only the worker with the right password joined: {joined}"
    assert intruder.proc.poll() is None, "the refused worker keeps trying (it is not our process to stop)"


def _session(conf_path, port):
    from evofarm.net.session import make_config

    conf = make_config("client", [tls(port)], None, conf_path)
    conf.insert_json5("connect/timeout_ms", "5000")
    conf.insert_json5("connect/exit_on_failure", "true")
    return zenoh.open(conf)


def test_the_acl_lets_a_worker_do_only_what_a_worker_does(tmp_path, procs):
    port, server_conf, worker_conf = secured(procs, tmp_path, "router/acl.json5")
    dash_conf = deployed(tmp_path, "clients/dashboard.json5")
    # A second farm the worker credentials have no rules for, and farm "lab" that runs long.
    run_farm(procs, tmp_path, port, server_conf, server_conf, farm="other", evaluations=100000)
    srv, fleet = run_farm(procs, tmp_path, port, server_conf, worker_conf, evaluations=100000)
    token = (tmp_path / "lab" / "control.token").read_text().strip()
    w = _session(worker_conf, port)
    try:
        # Worker credentials: work is allowed (tasks, results, pongs); a dashboard may read the status.
        for _ in range(150):
            status = json.loads(evofarm("status", "--connect", tls(port), "--zenoh-config", str(dash_conf),
                                        "--farm", "lab", "--json").stdout)
            if status["evaluations"] >= 2 and any(x["last_pong_s"] is not None for x in status["workers"]):
                break
            time.sleep(0.5)
        else:
            raise AssertionError(f"the worker with worker credentials did not work: {status}")
        # ... stopping the run is not, even with the right control token; nor from a dashboard.
        for conf in (worker_conf, dash_conf):
            done = evofarm("control", "stop", "--token", token, "--farm", "lab", "--connect", tls(port),
                           "--zenoh-config", str(conf))
            assert done.returncode == 1 and "no server answered" in done.stderr, done.stderr
        assert srv.proc.poll() is None, "the run goes on"
        # ... reading another farm's keys is not.
        assert list(w.get("evofarm/other/status", payload=wire.encode("get_status"), timeout=2.0)) == []
        done = evofarm("status", "--connect", tls(port), "--zenoh-config", str(worker_conf), "--farm", "other")
        assert done.returncode == 1
        # ... and a queryable impersonating the server never answers anyone.
        fake = w.declare_queryable("evofarm/lab/experiment", lambda q: (q.reply(q.key_expr, b"FAKE"), q.drop()))
        time.sleep(0.5)
        other = _session(server_conf, port)
        try:
            got = [r.ok.payload.to_bytes() for r in other.get(
                "evofarm/lab/experiment", payload=wire.encode("get_experiment", hash="x"), timeout=2.0,
                consolidation=zenoh.ConsolidationMode.NONE, target=zenoh.QueryTarget.ALL) if r.ok is not None]
        finally:
            other.close()
        assert got and b"FAKE" not in got, "only the real server answered"
        fake.undeclare()
        # The server's own credentials may steer the run.
        done = evofarm("control", "stop", "--token", token, "--farm", "lab", "--connect", tls(port),
                       "--zenoh-config", str(server_conf))
        assert done.returncode == 0, done.stderr
        assert srv.wait(30) == 0
    finally:
        w.close()

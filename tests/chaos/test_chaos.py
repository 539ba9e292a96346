"""Short versions of the chaos campaigns (`campaigns.py`; the full ones are in
docs/reliability.md): real processes killed with -9, a real hostile client, a real full disk."""

from __future__ import annotations

import pytest

from . import campaigns

pytestmark = pytest.mark.farm


def test_kills_of_server_workers_and_router_lose_no_acknowledged_result(tmp_path):
    out = campaigns.kills(server_kills=3, worker_kills=3, router_kills=1, seed=7, tmp=tmp_path, say=lambda _: None)
    assert (out["server_kills"], out["router_kills"]) == (3, 1) and out["worker_kills"] >= 2
    assert out["acknowledged"] > 100, out
    assert out["lost"] == 0 and out["duplicated"] == 0, out
    assert out["last_server_exit"] == 130 and out["server_tracebacks"] == 0, out
    events = (tmp_path / "run" / "events.log").read_text()
    assert events.count("resumed at") == 3


@pytest.mark.serial
def test_a_hostile_flood_crashes_nothing_changes_nothing_and_costs_little(tmp_path):
    # At 1,000 messages a second: faster, the flooding client takes one of this machine's two
    # cores itself and the rate says more about the machine than the farm (docs/reliability.md).
    out = campaigns.hostile(messages=6000, seed=3, window_s=5.0, rate_limit=1000, tmp=tmp_path, say=lambda _: None)
    assert out["messages"] >= 6000 and set(out["per_key"]) >= {"task", "result", "control", "ping", "state", "status"}
    assert out["server_alive"] and out["server_tracebacks"] == 0 and out["fleet_restarts"] == 0, out
    assert out["dashboard_running"] and out["dashboard_invalid_feed"] > 0, out
    assert out["results_from_rogues"] == 0 and not out["forged_best"] and out["marked_failed"] == 0, out
    assert out["leaked_pongs"] == 0, "a worker answered a ping that did not carry its lease's token"
    c = out["counters"]
    assert c.get("unconfirmed_losses", 0) >= 1 and c["lost_leases"] == c["unconfirmed_losses"], \
        "the sitters' leases (as many as there was work for) timed out without counting as attempts"
    assert out["log_bytes_per_message"] < 50, out
    assert out["server_rss_kb_after"] - out["server_rss_kb_before"] < 30_000, out
    assert out["rate_kept"] >= 0.6, out  # 5 s windows of ~15 evaluations; the full campaign's figure is in docs/reliability.md


def test_a_full_disk_stops_the_farm_until_space_returns_and_loses_nothing(tmp_path):
    """The journal's thread died on ENOSPC and the server waited for it for good: no replies, no
    progress, Ctrl-C ignored, the failed write's records dropped from memory. Now a real full disk
    (a small tmpfs) stops the handing out of work and every acknowledgement, says why once (log,
    status), keeps the records and tries again, and the farm goes on by itself when space comes
    back; Ctrl-C on a full disk still stops the server, and no acknowledged result is lost."""
    try:
        out = campaigns.disk_full(cycles=1, seed=4, tmp=tmp_path, say=lambda _: None)
    except campaigns.NoTmpfs as err:
        pytest.skip(f"cannot mount a tmpfs here: {err}")
    assert "No space left on device" in out["journal_error"]
    assert out["evaluations_while_full"] == 0 and out["acks_while_full"] == 0, out
    assert len(out["resume_s"]) == 1, out
    assert out["ctrl_c_exit"] == 130, out
    assert out["said_full"] == 2 and out["said_again"] == 1 and out["server_tracebacks"] == 0, out
    assert out["acknowledged"] > 20 and out["lost"] == 0 and out["duplicated"] == 0, out
    assert out["resume_exit"] == 0, "the run resumes once the disk has room"


@pytest.mark.serial
def test_hosts_cut_off_by_the_network_lose_nothing_and_the_farm_is_back_within_seconds(tmp_path):
    """A router, a server and two worker hosts in network namespaces of their own on veth links:
    a worker host cut off (its link down) longer than the pong timeout, then the server, then a
    worker host held to 1 Mbit/s. The cut-off worker's tasks are done by the other meanwhile,
    the rate is back within 10 s of each heal, and no acknowledged result is lost."""
    try:
        out = campaigns.partitions(partition_s=8.0, pong_timeout_s=3.0, slow_s=4.0, seed=2, tmp=tmp_path,
                                   say=lambda _: None)
    except campaigns.NoNetns as err:
        pytest.skip(f"cannot make network namespaces here: {err}")
    assert out["w1_lost_leases"] >= 1 and out["evaluations_while_w1_cut"] > 0, out
    assert out["w1_recovered_s"] is not None and out["w1_recovered_s"] <= 10, out
    assert out["server_recovered_s"] is not None and out["server_recovered_s"] <= 10, out
    assert out["rate_w2_at_1mbit"] >= 0.5 * out["base_rate"], out
    assert out["acknowledged"] > 20 and out["lost"] == 0 and out["duplicated"] == 0, out
    assert out["server_exit"] == 130 and out["tracebacks"] == 0, out

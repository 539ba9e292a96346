"""The dashboard against real farms on loopback, driven by Textual's pilot: it follows the
farm, pauses and resumes dispatch, says when the server is gone and reconnects by itself,
lets the user pick one of several farms, and quitting it leaves the server running."""

from __future__ import annotations

import asyncio
import time

import pytest

from evofarm.dashboard.app import DashboardApp, FarmPicker
from evofarm.dashboard.link import FarmLink
from evofarm.dashboard.widgets import PopulationGrid, Summary, WorkersTable
from evofarm.net.session import make_config

from ..farm_helpers import SLOW, Proc, endpoint, experiment_file, free_port, server, workers

pytestmark = pytest.mark.farm


async def until(pilot, check, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return
        await pilot.pause(0.2)
    app = pilot.app
    raise AssertionError(f"no {what} within {timeout} s; connection "
                         f"{app.query_one(Summary).connection!r}; status {str(app.status)[:600]}")


def dashboard(port: int, farm: str | None = None, token: str | None = None) -> DashboardApp:
    return DashboardApp(FarmLink(make_config("client", [endpoint(port)]), token), farm, where=endpoint(port))


def test_dashboard_follows_pauses_resumes_and_survives_a_server_restart(tmp_path, procs):
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    srv = server(procs, tmp_path, exp, "dash", port)
    workers(procs, tmp_path, port, 1)
    token = (tmp_path / "dash" / "control.token").read_text().strip()
    app = dashboard(port, token=token)  # no --farm: the only farm on the router
    state = {}

    async def scenario():
        async with app.run_test(size=(160, 50)) as pilot:
            await until(pilot, lambda: app.status and app.status["evaluations"] >= 2, 90, "evaluations")
            assert app.farm == "dash"
            assert len(app.query_one(PopulationGrid).cells) == 56
            await until(pilot, lambda: app.query_one(WorkersTable).row_count == 1, 10, "worker row")
            assert f"tournaments {app.status['tournaments']}" in str(app.query_one(Summary).render())

            await pilot.press("p")
            await until(pilot, lambda: app.status["paused"], 10, "pause")
            await until(pilot, lambda: app.status["in_flight"] == 0, 30, "in-flight tasks finished")
            frozen = app.status["evaluations"]
            await pilot.pause(2.5)
            assert app.status["evaluations"] == frozen and app.status["in_flight"] == 0, "paused: no dispatch"
            await pilot.press("p")
            await until(pilot, lambda: not app.status["paused"] and app.status["evaluations"] > frozen, 60,
                        "evaluations after resume")

            srv.kill()
            await until(pilot, lambda: "disconnected" in app.query_one(Summary).connection, 15, "disconnected")
            state["before"] = app.status["evaluations"]
            again = Proc(["server", str(tmp_path / "dash"), "--listen", endpoint(port)], tmp_path, "server2")
            procs.append(again)
            state["server"] = again
            await until(pilot, lambda: app.query_one(Summary).connection == "connected"
                        and any("resumed at" in text for text in app.shown_events), 60,
                        "reconnection, and the new server's events in the log")
            await pilot.press("q")

    asyncio.run(scenario())
    assert not app.is_running
    time.sleep(1.0)
    assert state["server"].proc.poll() is None, "quitting the dashboard leaves the server running"


def test_with_several_farms_and_no_farm_given_the_user_picks_one(tmp_path, procs):
    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    server(procs, tmp_path, exp, "alpha", port)
    server(procs, tmp_path, exp, "beta", port, connect=True, name="server-b")
    app = dashboard(port)

    async def scenario():
        async with app.run_test(size=(160, 50)) as pilot:
            await until(pilot, lambda: isinstance(app.screen, FarmPicker), 20, "farm picker")
            await pilot.press("down", "enter")
            await until(pilot, lambda: app.status is not None, 20, "state of the chosen farm")
            assert app.farm == "beta" and app.status["farm"] == "beta"
            await pilot.press("p")  # no token: refused, the farm goes on
            await pilot.pause(1.0)
            assert not app.status["paused"]

    asyncio.run(scenario())


def test_with_no_router_it_says_unreachable_and_keeps_trying():
    port = free_port()  # nothing listens there
    app = dashboard(port, farm="nowhere")

    async def scenario():
        async with app.run_test(size=(160, 50)) as pilot:
            await until(pilot, lambda: "unreachable" in app.query_one(Summary).connection, 10, "unreachable")
            assert endpoint(port) in app.query_one(Summary).connection
            await pilot.press("q")

    asyncio.run(scenario())
    assert not app.is_running


def test_a_state_message_that_is_not_a_whole_status_is_ignored_and_counted(tmp_path, procs):
    """A 33-byte put on evofarm/<farm>/state (`{"v": 2, "type": "status", "status": {"farm": F}}`)
    gave every open dashboard a traceback (apply_status: KeyError 'evaluations'). Now it, and
    statuses with a wrong type or a grid that is not whole, are counted and ignored, and the
    dashboard goes on with the real feed."""
    import zenoh

    from evofarm.common import wire

    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    server(procs, tmp_path, exp, "dash", port)
    workers(procs, tmp_path, port, 1)
    app = dashboard(port, "dash")
    hostile = [wire.encode("status", status={"farm": "dash"})]
    conf = make_config("client", [endpoint(port)])
    rogue = zenoh.open(conf)

    async def scenario():
        async with app.run_test(size=(160, 50)) as pilot:
            await until(pilot, lambda: app.status and app.status["evaluations"] >= 1, 90, "evaluations")
            good = dict(app.status)
            hostile.append(wire.encode("status", status={**good, "evaluations": "many"}))
            hostile.append(wire.encode("status", status={**good, "cells": good["cells"][:3]}))
            hostile.append(wire.encode("status", status={**good, "workers": [{"id": "w"}]}))
            hostile.append(wire.encode("status", status={**good, "last_window": [10_000]}))
            assert len(hostile[0]) < 40
            for payload in hostile * 5:
                rogue.put("evofarm/dash/state", payload)
            await until(pilot, lambda: app.link.invalid >= len(hostile) * 5, 20, "the hostile messages counted")
            seen = app.updates
            await until(pilot, lambda: app.updates > seen + 2, 20, "the real feed going on")
            assert app.is_running and app.status["evaluations"] >= good["evaluations"]
            await pilot.press("q")

    try:
        asyncio.run(scenario())
    finally:
        rogue.close()
    assert not app.is_running


def test_a_fleet_larger_than_a_status_is_paged_by_status_and_the_dashboard(tmp_path, procs):
    """A status carries `wire.STATUS_WORKERS` workers, so that it stays under the wire cap
    however large the fleet; `evofarm status` asks for every page, the dashboard pages with ]."""
    import json
    import subprocess

    import zenoh

    from evofarm.common import wire

    from ..farm_helpers import EVOFARM

    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    server(procs, tmp_path, exp, "big", port)
    fleet = zenoh.open(make_config("client", [endpoint(port)]))
    n = wire.STATUS_WORKERS + 20
    names = [f"w{i:04d}" for i in range(n)]
    tokens = [fleet.liveliness().declare_token(f"evofarm/big/alive/{w}") for w in names]
    time.sleep(1.0)
    asks = [fleet.get("evofarm/big/task", zenoh.handlers.FifoChannel(2),
                      payload=wire.encode("get_task", worker=w, host="h", wait_s=0.0), timeout=10.0) for w in names]
    for replies in asks:
        list(replies)  # a task or "none": either way the worker has its entry now
    app = dashboard(port, "big")

    async def scenario():
        async with app.run_test(size=(160, 50)) as pilot:
            table = app.query_one(WorkersTable)
            await until(pilot, lambda: app.status and app.status["workers_total"] == n, 30, f"{n} workers")
            assert table.row_count == wire.STATUS_WORKERS and f"of {n}" in str(table.border_title)
            await pilot.press("]")
            await until(pilot, lambda: table.row_count == 20, 10, "the second page")
            assert str(table.border_title).startswith(f"workers {wire.STATUS_WORKERS + 1}-{n} of {n}")
            await pilot.press("[")
            await until(pilot, lambda: table.row_count == wire.STATUS_WORKERS, 10, "the first page again")
            await pilot.press("q")

    try:
        asyncio.run(scenario())
        done = subprocess.run([EVOFARM, "status", "--connect", endpoint(port), "--farm", "big", "--json"],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        listed = json.loads(done.stdout)["workers"]
        assert sorted(w["id"] for w in listed) == names
    finally:
        del tokens
        fleet.close()


def test_a_live_map_elites_farm_shows_its_archive_in_the_dashboard_and_the_status(tmp_path, procs):
    import json
    import subprocess

    from evofarm.dashboard.widgets import ArchiveMap

    from ..farm_helpers import EVOFARM

    port = free_port()
    exp = experiment_file(tmp_path, "me", 'preset = "darwin-e16-me"\n[evolution]\nmin_upright_s = 0.0\n')
    server(procs, tmp_path, exp, "qd", port)
    workers(procs, tmp_path, port, 1)
    app = dashboard(port, "qd")

    async def scenario():
        async with app.run_test(size=(160, 50)) as pilot:
            await until(pilot, lambda: app.status and (app.status.get("archive") or {}).get("elites", 0) >= 3, 90,
                        "an archive of three elites")
            shown = app.query_one(ArchiveMap)
            await until(pilot, lambda: "elites" in str(app.query_one("#archive-counts").render()), 10, "counts")
            assert shown.display and not app.query_one(PopulationGrid).display
            assert "duty_contact_FootR" in str(app.query_one("#archive-map").render())
            await pilot.press("q")

    asyncio.run(scenario())
    done = subprocess.run([EVOFARM, "status", "--connect", endpoint(port), "--farm", "qd"], capture_output=True,
                          text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 0 and "archive: " in done.stdout and "of 800 cells" in done.stdout, done.stdout
    done = subprocess.run([EVOFARM, "status", "--connect", endpoint(port), "--farm", "qd", "--json"],
                          capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert json.loads(done.stdout)["archive"]["cells"] == 800


def test_markup_in_a_host_name_and_forged_states_that_pass_the_check_crash_no_dashboard(tmp_path, procs):
    """A registered client whose host is ``[/]`` crashed every open dashboard (the workers table
    parsed it as markup), and so did states that pass `wire.check_status`: markup in ``unit``, a
    best without a fitness, an event time of 1e308 or -1e18, cells at +-1e308. Each now arrives
    for real (a rogue client's task request, rogue puts on the state feed) and is shown as text."""
    import zenoh

    from evofarm.common import wire

    from ..farm_helpers import Probe

    port = free_port()
    exp = experiment_file(tmp_path, "slow", SLOW.format(timeout=5))
    server(procs, tmp_path, exp, "dash", port)
    workers(procs, tmp_path, port, 1)
    probe = Probe(port)
    probe.register("dash", "rogue-1")
    probe.raw_get("evofarm/dash/task", wire.encode("get_task", worker="rogue-1", host="[/]", wait_s=0.0, count=1))
    app = dashboard(port, "dash")
    rogue = zenoh.open(make_config("client", [endpoint(port)]))

    async def scenario():
        async with app.run_test(size=(160, 50)) as pilot:
            await until(pilot, lambda: app.status and any(w["host"] == "[/]" for w in app.status["workers"]), 60,
                        "the rogue's row")
            await pilot.pause(0.5)
            assert app.is_running
            table = app.query_one(WorkersTable)
            assert any(str(table.get_row_at(r)[0]) == "[/]" for r in range(table.row_count)), "shown as text"
            good = dict(app.status)
            cells = [dict(c) for c in good["cells"]]
            cells[0]["fitness"], cells[1]["fitness"] = 1e308, -1e308
            forged = [{**good, "unit": "[/]"}, {**good, "best": {"id": 1, "fitness": None}},
                      {**good, "events": [[10**6, 1e308, "late"]], "event_count": 10**6},
                      {**good, "events": [[10**6 + 1, -1e18, "early"]], "event_count": 10**6 + 1},
                      {**good, "cells": cells}]
            for status in forged:
                wire.check_status(status)  # each passes the check a dashboard makes
                rogue.put("evofarm/dash/state", wire.encode("status", status=status))
                await pilot.pause(0.3)
            seen = app.updates
            await until(pilot, lambda: app.updates > seen + 2, 20, "the real feed going on")
            assert app.is_running
            assert any(text in ("late", "early") for text in app.shown_events), "the forged events were shown"
            await pilot.press("q")

    try:
        asyncio.run(scenario())
    finally:
        rogue.close()
        probe.close()
    assert not app.is_running

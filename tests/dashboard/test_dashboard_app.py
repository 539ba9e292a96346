"""The dashboard app fed a fixed farm state (made by the real scheduler): what it shows, the
grid's selection, and SVG snapshots that catch layout regressions."""

from __future__ import annotations

import asyncio
import time

import pytest
from textual_plotext import PlotextPlot

from evofarm.dashboard.app import DashboardApp, Presence, StatusArrived, WorkersPage
from evofarm.common.descriptors import Dim
from evofarm.dashboard.widgets import ArchiveMap, CellDetails, FrontPlot, PopulationGrid, PopulationList, Summary, WorkersTable
from evofarm.server.selection import GridTournament, MapElites

from .farm_state import farm_state


@pytest.fixture
def utc(monkeypatch):
    monkeypatch.setenv("TZ", "UTC")
    time.tzset()
    yield
    monkeypatch.undo()
    time.tzset()


def shown(widget) -> str:
    return str(widget.render())


def test_the_app_shows_the_grid_workers_counts_and_the_selected_cell():
    status = farm_state(workers=6)

    async def scenario():
        app = DashboardApp()
        async with app.run_test(size=(160, 50)) as pilot:
            app.apply_status(status, now=10.0)
            await pilot.pause()
            grid = app.query_one(PopulationGrid)
            assert len(grid.cells) == 56
            text = shown(grid)
            assert text.count("eval") >= 3, "the busy workers' cells are marked"
            assert "[" in text, "the latest tournament window is outlined"
            summary = shown(app.query_one(Summary))
            assert f"tournaments {status['tournaments']}" in summary and "drained: lab00" in summary
            assert "3000 tournaments" in summary, "the stop condition and its progress"
            assert app.query_one(WorkersTable).row_count == 6
            await pilot.press("right", "down")
            assert grid.selected == 9
            details = shown(app.query_one(CellDetails))
            cell = status["cells"][9]
            assert f"individual {cell['id']}" in details and "age" in details
            # A second state with a worker gone from the server's table: its row goes too.
            smaller = dict(status, workers=status["workers"][:4])
            app.apply_status(smaller, now=11.0)
            await pilot.pause()
            assert app.query_one(WorkersTable).row_count == 4

    asyncio.run(scenario())


class RankedSearch(GridTournament):
    """A strategy shown as a list, with a column of its own (as a Pareto strategy has its ranks)."""

    layout = "list"

    def view_fields(self, ind):
        return {"rank": ind.id % 3 + 1, "age": ind.id % 7}


def test_a_strategy_without_a_grid_is_shown_as_a_list_best_first_with_its_own_columns():
    status = farm_state(strategy=RankedSearch)
    assert status["layout"] == "list"
    ranked = sorted((c for c in status["cells"] if c["fitness"] is not None), key=lambda c: -c["fitness"])

    async def scenario():
        app = DashboardApp()
        async with app.run_test(size=(160, 50)) as pilot:
            app.apply_status(status, now=10.0)
            await pilot.pause()
            listed = app.query_one(PopulationList)
            assert listed.display and not app.query_one(PopulationGrid).display
            assert listed.row_count == 56
            assert [str(c.label) for c in listed.ordered_columns][-1] == "rank"
            assert listed.get_row_at(0)[0] == str(ranked[0]["id"]), "the fittest first"
            assert [str(v) for v in listed.get_row_at(0)[3:]] == [str(ranked[0]["id"] % 7), str(ranked[0]["id"] % 3 + 1)]
            front = str(app.query_one(FrontPlot).render())
            assert app.query_one(FrontPlot).display and "●" in front and "·" in front and "age (tournaments)" in front
            await pilot.press("down")
            details = str(app.query_one(CellDetails).render())
            assert f"individual {ranked[1]['id']}" in details and "rank" in details and "cell (" not in details
            app.apply_status(farm_state(strategy=RankedSearch, results=420), now=11.0)
            await pilot.pause()
            assert listed.selected == status["cells"].index(ranked[1]), "the selection stays on its individual"
            app.apply_status(farm_state(), now=12.0)  # a grid strategy's farm: the grid again
            await pilot.pause()
            assert app.query_one(PopulationGrid).display and not listed.display
            assert not app.query_one(FrontPlot).display, "no ages: no plot"

    asyncio.run(scenario())


def archive_strategy(template, mutator, rows, cols, rng):
    return MapElites(template, mutator, rows, cols, rng, dims=[Dim("duty_r", 0.0, 1.0), Dim("duty_l", 0.0, 1.0)],
                     bins=(8, 6))


def test_a_map_elites_farm_is_shown_as_its_archive_with_coverage_and_qd_score():
    status = farm_state(strategy=archive_strategy)
    archive = status["archive"]
    filled = [(r, c, v) for r, row in enumerate(archive["grid"]) for c, v in enumerate(row) if v is not None]
    assert status["layout"] == "archive" and len(archive["grid"]) == 8 and len(archive["grid"][0]) == 6
    assert 3 <= len(filled) == archive["elites"] < 48 and archive["cells"] == 48

    async def scenario():
        app = DashboardApp()
        async with app.run_test(size=(160, 50)) as pilot:
            app.apply_status(status, now=10.0)
            await pilot.pause()
            shown_map = app.query_one(ArchiveMap)
            assert shown_map.display and not app.query_one(PopulationGrid).display
            assert not app.query_one(PopulationList).display
            lines = str(app.query_one("#archive-map").render()).splitlines()
            assert lines[0].startswith("↑ duty_r 0 to 1") and lines[-1].startswith("→ duty_l 0 to 1")
            r, c, v = max(filled, key=lambda f: f[2])
            assert lines[1 + 7 - r][5 * c: 5 * c + 5].strip() == f"{v:.2f}", "the first dimension upwards"
            er, ec = next((r, c) for r in range(8) for c in range(6) if archive["grid"][r][c] is None)
            assert lines[1 + 7 - er][5 * ec: 5 * ec + 5] == " " * 5, "an empty cell is blank"
            counts = str(app.query_one("#archive-counts").render())
            assert f"elites {len(filled)} of 48 cells" in counts and f"{status['best']['fitness']:.4g}" in counts
            assert f"coverage {100 * len(filled) / 48:.1f} %" in str(app.query_one("#coverage-label").render())
            app.apply_status(farm_state(), now=12.0)  # a grid strategy's farm: the grid again
            await pilot.pause()
            assert app.query_one(PopulationGrid).display and not shown_map.display

    asyncio.run(scenario())


def test_controls_without_a_farm_link_only_warn():
    async def scenario():
        app = DashboardApp()
        async with app.run_test(size=(160, 50)) as pilot:
            app.apply_status(farm_state(), now=1.0)
            await pilot.press("p", "c", "s")
            await pilot.pause()
            assert not app.screen_stack[-1].__class__.__name__ == "ConfirmStop"
            assert app.is_running

    asyncio.run(scenario())


def test_what_the_link_delivers_after_the_view_is_gone_is_dropped():
    """A farm's state that arrives while the app shuts down (its screens already closed) crashed
    it with NoMatches '#summary'; the feed's threads cannot know the app is closing."""
    status = farm_state()
    app = DashboardApp()

    async def scenario():
        async with app.run_test(size=(160, 50)) as pilot:
            app.apply_status(status, now=1.0)
            await pilot.pause()
        assert not app.is_running
        app.on_status_arrived(StatusArrived(dict(status, evaluations=status["evaluations"] + 1)))
        app.on_workers_page(WorkersPage(status))
        app.on_presence(Presence(False))
        app._set_connection("connected")
        app._check_stale()
        assert app.status["evaluations"] == status["evaluations"]

    asyncio.run(scenario())


def test_the_charts_have_axes_with_values_and_labels():
    status = farm_state(workers=6)

    async def scenario():
        app = DashboardApp()
        async with app.run_test(size=(160, 50)) as pilot:
            for k in range(10):  # ten states a second apart, 100 more evaluations each
                app.apply_status(dict(status, evaluations=status["evaluations"] + 100 * k), now=5.0 + k)
            await pilot.pause()
            fitness = app.query_one("#fitness", PlotextPlot).render().plain
            rows = [h for h in status["history"] if h[2] is not None]
            assert "tournaments" in fitness and "max" in fitness and "mean" in fitness
            assert str(rows[-1][0]) in fitness.split("\n")[-3], "the last step is the x axis' last tick"
            ticks = [float(line.split("┤")[0]) for line in fitness.split("\n") if "┤" in line]
            assert len(ticks) >= 3 and max(ticks) == pytest.approx(max(h[2] for h in rows), abs=0.01)
            rate = app.query_one("#rate", PlotextPlot).render().plain
            assert "seconds (0 = now)" in rate and "-9" in rate
            assert [float(line.split("┤")[0]) for line in rate.split("\n") if "┤" in line][0] == 100.0
            assert "evaluations/s: 100.0" in str(app.query_one("#rate-label").render())

    asyncio.run(scenario())


def _fed(state):
    async def run_before(pilot):
        pilot.app.apply_status(state, now=5.0)
        await pilot.pause()
    return run_before


def test_snapshot_of_a_small_farm(snap_compare, utc):
    assert snap_compare(DashboardApp(), terminal_size=(160, 50), run_before=_fed(farm_state(workers=6)))


def test_snapshot_of_the_stop_confirmation(snap_compare, utc):
    state = farm_state(workers=6)

    async def run_before(pilot):
        await _fed(state)(pilot)
        from evofarm.dashboard.app import ConfirmStop

        pilot.app.push_screen(ConfirmStop("demo-farm"))
        await pilot.pause()

    assert snap_compare(DashboardApp(), terminal_size=(160, 50), run_before=run_before)

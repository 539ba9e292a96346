"""Provides the evofarm dashboard (SPEC 7): a Textual app watching one farm.

It shows the population grid (or, for a strategy without one, the population list), the workers, the fitness curves, the counts and the event log of
the farm it follows, from the server's state feed (see `link`). Keys pause and resume dispatch,
drain and undrain the machine of the selected worker, write a checkpoint and stop the run (after
a confirmation); ``[`` and ``]`` page through a fleet larger than a status carries
(`wire.STATUS_WORKERS`); quitting never stops the run. When the server goes away the app says so and
picks the farm up again when it comes back (Zenoh reconnects the session by itself).
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

from rich.text import Text
from textual import work
from textual.worker import get_current_worker
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.screen import ModalScreen
from textual.widgets import Button, Footer, Header, Label, OptionList, RichLog

from evofarm.common import wire

from .widgets import ArchiveMap, CellDetails, FitnessCurves, FrontPlot, PopulationGrid, PopulationList, Summary, WorkersTable

STALE_S = 3.0  # no feed message for this long (6 periods) means the server is unreachable
RATE_WINDOW_S = 10.0  # evaluations per second are averaged over this window


def clock(wall: float) -> str:
    """A server's wall time as the local HH:MM:SS ("--:--:--" for one no clock can show)."""
    try:
        return time.strftime("%H:%M:%S", time.localtime(wall))
    except (OverflowError, OSError, ValueError):
        return "--:--:--"


class StatusArrived(Message):
    def __init__(self, status: dict[str, Any]) -> None:
        super().__init__()
        self.status = status


class WorkersPage(Message):
    """A status asked for with a later page of workers than the feed carries."""

    def __init__(self, status: dict[str, Any]) -> None:
        super().__init__()
        self.status = status


class Presence(Message):
    def __init__(self, up: bool) -> None:
        super().__init__()
        self.up = up


class ConfirmStop(ModalScreen[bool]):
    """Asks before stopping the run."""

    BINDINGS = [Binding("y", "answer(True)", "yes"), Binding("n,escape", "answer(False)", "no")]

    def __init__(self, farm: str) -> None:
        super().__init__()
        self.farm = farm

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label(f"Stop the run of farm {self.farm}? The server writes a checkpoint and exits; "
                        "starting it again on its run directory resumes the run.")
            with Horizontal():
                yield Button("Stop the run (y)", variant="error", id="yes")
                yield Button("Cancel (n)", variant="primary", id="no")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


class FarmPicker(ModalScreen[str]):
    """Lets the user choose one of several farms on the router."""

    def __init__(self, farms: list[str]) -> None:
        super().__init__()
        self.farms = farms

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label("Several farms share this router; choose one (Enter):")
            yield OptionList(*(Text(f) for f in self.farms), id="farms")  # names from the router: text, not markup

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        self.dismiss(self.farms[event.option_index])


class DashboardApp(App):
    """The dashboard.

    Args:
        link: the farm link (None: the state is fed by `apply_status`, as tests and snapshots do).
        farm: the farm to follow (None: the only one on the router, or the user picks).
        where: the endpoint shown while connecting.
    """

    CSS_PATH = "app.tcss"
    TITLE = "evofarm"
    BINDINGS = [
        Binding("p", "pause", "pause/resume"),
        Binding("d", "drain(True)", "drain machine"),
        Binding("u", "drain(False)", "undrain"),
        Binding("c", "checkpoint", "checkpoint"),
        Binding("s", "stop", "stop run"),
        Binding("[", "workers_page(-1)", "workers page", show=False),
        Binding("]", "workers_page(1)", "workers page", show=False),
        Binding("q", "quit", "quit"),
        Binding("ctrl+c", "interrupt", "quit", show=False, priority=True),
    ]

    def __init__(self, link=None, farm: str | None = None, where: str = "") -> None:
        super().__init__()
        self.link, self.farm, self.where = link, farm, where
        self.status: dict[str, Any] | None = None
        self.last_feed: float | None = None
        self.last_event = 0  # number of the last event shown
        self.shown_events: deque = deque(maxlen=2000)  # their texts (what the log holds)
        self.server_session: str | None = None
        self.samples: deque = deque()  # (monotonic time, evaluations) for the rate
        self.rates: deque = deque(maxlen=240)  # (monotonic time, evaluations/s), the rate chart
        self.updates = 0
        self.update_s = 0.0  # time spent applying states (the benchmark reads it)
        self.interrupted = False  # left with Ctrl-C (`evofarm run` then stops the run too)
        self.ends_with = None  # a thread whose end closes the app (`evofarm run`: the server's)
        self.workers_page = 0  # the page of workers shown (0: the feed's own)
        self.page_status: dict[str, Any] | None = None  # the status holding that page, once asked

    # ---- layout ------------------------------------------------------------------------------

    def compose(self) -> ComposeResult:
        yield Header(show_clock=False)
        with Horizontal(id="main"):
            with Vertical(id="left"):
                yield Summary(id="summary")
                yield PopulationGrid(id="grid")
                yield ArchiveMap(id="archive")
                yield PopulationList(id="population")
                yield FrontPlot(id="front")
                yield CellDetails(id="details")
            with Vertical(id="right"):
                yield FitnessCurves(id="curves")
                yield WorkersTable(id="workers")
                yield RichLog(id="events", wrap=False, markup=False, max_lines=2000)
        yield Footer()

    def on_mount(self) -> None:
        self.query_one("#events", RichLog).border_title = "events"
        self.query_one("#workers", WorkersTable).border_title = "workers"
        self.query_one("#grid", PopulationGrid).border_title = "population"
        self.query_one("#details", CellDetails).show(0, None)
        self.query_one("#grid", PopulationGrid).focus()
        self.mounted_at = time.monotonic()
        if self.link is not None:
            self.query_one("#summary", Summary).connection = f"connecting to {self.where}".strip()
            self.set_interval(1.0, self._check_stale)
            self.set_interval(1.0, lambda: self.workers_page and self.fetch_page())
            self.connect()
        if self.ends_with is not None:
            self.set_interval(0.2, lambda: self.ends_with.is_alive() or self.exit())

    # ---- the link (blocking calls on worker threads) ------------------------------------------

    @work(thread=True, exclusive=True, group="connect")
    def connect(self) -> None:
        try:
            self._connect()
        except Exception as err:  # a bad configuration, a closed session: say it, never a traceback
            self.call_from_thread(self._set_connection, f"cannot connect: {err}")

    def _connect(self) -> None:
        link = self.link
        link.open(give_up=lambda: get_current_worker().is_cancelled)
        farm = self.farm
        while farm is None:
            farms = link.farms()
            if len(farms) == 1:
                farm = farms[0]
            elif farms:
                self.call_from_thread(self.push_screen, FarmPicker(farms), self._picked)
                return
            else:
                self.call_from_thread(self._set_connection, "no farm on the router yet (waiting)")
                time.sleep(2.0)
        self._follow(farm)

    def _picked(self, farm: str) -> None:
        self._start_following(farm)

    @work(thread=True, exclusive=True, group="connect")
    def _start_following(self, farm: str) -> None:
        try:
            self._follow(farm)
        except Exception as err:
            self.call_from_thread(self._set_connection, f"cannot follow farm {farm}: {err}")

    def _follow(self, farm: str) -> None:
        self.farm = farm
        self.call_from_thread(self._set_title, farm)
        self.call_from_thread(self._set_connection, f"waiting for farm {farm}'s server")
        self.link.watch(farm, lambda s: self.post_message(StatusArrived(s)), lambda up: self.post_message(Presence(up)))

    @work(thread=True, exclusive=True, group="full")
    def fetch_full(self) -> None:
        """The status with the recent events (after a (re)connection or a gap in the feed)."""
        try:
            status = self.link.status(events_after=self.last_event)
        except Exception:  # no server right now, or the session is closing: the feed goes on
            return
        if status is not None:
            self.post_message(StatusArrived(status))

    @work(thread=True, exclusive=True, group="page")
    def fetch_page(self) -> None:
        """The status with the page of workers shown (the feed carries the first only)."""
        try:
            status = self.link.status(workers_from=self.workers_page * wire.STATUS_WORKERS)
        except Exception:  # no server right now: the page waits for the next try
            return
        self.post_message(WorkersPage(status))

    @work(thread=True, group="control")
    def send_control(self, action: str, host: str | None = None) -> None:
        try:
            message = self.link.control(action, host)
            self.call_from_thread(self.notify, f"{action}: {message}")
        except Exception as err:  # refused, no server, or a closed session
            self.call_from_thread(self.notify, f"{action} refused: {err}", severity="error")

    # ---- state -------------------------------------------------------------------------------

    # The link's threads and the timers go on while the app shuts down, after its view is gone:
    # what they deliver then is dropped (is_running turns false before the screens close).

    def on_status_arrived(self, message: StatusArrived) -> None:
        if self.is_running and (self.farm is None or message.status.get("farm") == self.farm):
            self.apply_status(message.status)

    def on_workers_page(self, message: WorkersPage) -> None:
        if self.is_running and message.status.get("farm") == self.farm and self.workers_page:
            self.page_status = message.status
            self._show_workers()

    def _show_workers(self) -> None:
        """The workers table: the feed's page, or the one asked for; its title says which."""
        status = self.page_status if self.workers_page and self.page_status else self.status
        if status is None:
            return
        table = self.query_one("#workers", WorkersTable)
        table.update_state(status)
        total, first = status["workers_total"], status["workers_from"]
        table.border_title = (f"workers {first + 1}-{first + len(status['workers'])} of {total} ([ ] page)"
                              if total > wire.STATUS_WORKERS else "workers")

    def action_workers_page(self, step: int) -> None:
        pages = -(-(self.status or {}).get("workers_total", 0) // wire.STATUS_WORKERS)
        page = max(0, min(self.workers_page + step, pages - 1))
        if page != self.workers_page:
            self.workers_page, self.page_status = page, None
            if page and self.link is not None:
                self.fetch_page()
            self._show_workers()

    def on_presence(self, message: Presence) -> None:
        if not self.is_running:
            return
        if message.up:
            self._set_connection("connected")
            self.fetch_full()
        else:
            self._set_connection("disconnected: the server is gone (waiting for it to come back)")

    def _set_connection(self, text: str) -> None:
        if self.is_running:
            self.query_one("#summary", Summary).connection = text

    def _set_title(self, farm: str) -> None:
        self.sub_title = f"farm {farm}"

    def _check_stale(self) -> None:
        if not self.is_running:
            return
        summary = self.query_one("#summary", Summary)
        if self.last_feed is None:  # never heard from the farm yet
            if summary.connection.startswith("connecting") and time.monotonic() - self.mounted_at > STALE_S:
                summary.connection = (f"unreachable: no router accepts us at {self.where} "
                                      "(retrying; check the address and any credentials)")
            return
        if time.monotonic() - self.last_feed > STALE_S:
            if summary.connection == "connected":
                summary.connection = (f"disconnected: no state from the server for "
                                      f"{time.monotonic() - self.last_feed:.0f} s (reconnecting)")

    def apply_status(self, status: dict[str, Any], now: float | None = None) -> None:
        """Shows one state of the farm."""
        t0 = time.perf_counter()
        now = time.monotonic() if now is None else now
        self.status, self.last_feed = status, now
        summary = self.query_one("#summary", Summary)
        if summary.connection != "connected":
            summary.connection = "connected"
        self.samples.append((now, status["evaluations"]))
        while len(self.samples) > 2 and now - self.samples[0][0] > RATE_WINDOW_S:
            self.samples.popleft()
        (t_a, e_a), (t_b, e_b) = self.samples[0], self.samples[-1]
        rate = (e_b - e_a) / (t_b - t_a) if t_b > t_a else 0.0
        self.rates.append((now, rate))
        summary.update_state(status, rate)
        view = self._population_view(status)
        view.update_state(status)
        self.query_one("#front", FrontPlot).update_state(status)
        self.query_one("#details", CellDetails).show(view.selected, status)
        self.query_one("#curves", FitnessCurves).update_state(status, list(self.rates), now)
        self._show_workers()
        self._show_events(status)
        self.updates += 1
        self.update_s += time.perf_counter() - t0

    def _show_events(self, status: dict[str, Any]) -> None:
        events = status.get("events") or []
        log = self.query_one("#events", RichLog)
        session = status.get("server_session")
        if session != self.server_session:  # a new server session numbers its events from 1 again
            self.server_session, self.last_event = session, 0
        if events and events[0][0] > self.last_event + 1 and self.last_event and self.link is not None:
            self.fetch_full()  # the feed skipped some: ask for them
        for number, wall, text in events:
            if number > self.last_event:
                log.write(Text(f"{clock(wall)} {text}"))
                self.shown_events.append(text)
                self.last_event = number

    def _population_view(self, status: dict[str, Any]) -> PopulationGrid | PopulationList | ArchiveMap:
        """The grid, the list for a strategy without one, or the archive map of a strategy with an
        archive of elites (its `layout`); the others are hidden."""
        views = {"grid": self.query_one("#grid", PopulationGrid), "list": self.query_one("#population", PopulationList),
                 "archive": self.query_one("#archive", ArchiveMap)}
        shown = views.get(status.get("layout", "grid"), views["grid"])
        if not shown.display:
            for view in views.values():
                view.display = view is shown
            shown.focus()
        return shown

    def on_population_grid_selected(self, message: PopulationGrid.Selected) -> None:
        self.query_one("#details", CellDetails).show(message.index, self.status)

    def on_population_list_selected(self, message: PopulationList.Selected) -> None:
        self.query_one("#details", CellDetails).show(message.index, self.status)

    # ---- controls ----------------------------------------------------------------------------

    def _can_control(self) -> bool:
        if self.link is None or self.farm is None:
            self.notify("not connected to a farm", severity="warning")
            return False
        return True

    def action_pause(self) -> None:
        if self._can_control():
            paused = bool(self.status and self.status.get("paused"))
            self.send_control("resume" if paused else "pause")

    def action_drain(self, drain: bool) -> None:
        host = self.query_one("#workers", WorkersTable).selected_host()
        if host is None:
            self.notify("select a worker of the machine first (its row in the workers table)", severity="warning")
        elif self._can_control():
            self.send_control("drain" if drain else "undrain", host)

    def action_checkpoint(self) -> None:
        if self._can_control():
            self.send_control("checkpoint")

    def action_interrupt(self) -> None:
        self.interrupted = True
        self.exit()

    def action_stop(self) -> None:
        if self._can_control():
            self.push_screen(ConfirmStop(self.farm), lambda yes: yes and self.send_control("stop"))

    def on_unmount(self) -> None:
        if self.link is not None:
            self.link.close()

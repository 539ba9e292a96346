"""`evofarm dashboard` in a real terminal (tmux, 160x50) against a live farm: it shows the
worker ids, the grid and the tournament count, and never a traceback; without a terminal it
says so in one line."""

from __future__ import annotations

import re
import shutil
import subprocess
import time

import pytest

from ..farm_helpers import EVOFARM, endpoint, experiment_file, free_port, server, workers

pytestmark = pytest.mark.farm


def test_without_a_terminal_the_dashboard_says_so(tmp_path):
    done = subprocess.run([EVOFARM, "dashboard", "--connect", endpoint(free_port())], capture_output=True, text=True,
                          stdin=subprocess.DEVNULL, timeout=30)
    assert done.returncode == 1 and "needs a terminal" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.skipif(shutil.which("tmux") is None, reason="needs tmux")
def test_in_tmux_the_dashboard_shows_workers_grid_and_tournaments(tmp_path, procs):
    port = free_port()
    exp = experiment_file(tmp_path, "fast", """
        preset = "darwin-e16"
        [farm]
        ping_interval_s = 0.5
    """)
    server(procs, tmp_path, exp, "tty", port)
    workers(procs, tmp_path, port, 2)
    session = f"evofarm-test-{port}"
    # Textual draws on stderr: the pane shows everything, a traceback included (the pane stays).
    # COLUMNS/LINES unset: a tmux server started earlier may hand stale ones to its panes, and
    # Textual believes them before the terminal.
    subprocess.run(["tmux", "new-session", "-d", "-s", session, "-x", "160", "-y", "50",
                    f"env -u COLUMNS -u LINES {EVOFARM} dashboard --connect {endpoint(port)} --run-dir {tmp_path / 'tty'}; "
                    "echo dashboard-exit=$?; sleep 30"], check=True)
    # A detached session may take the server's default size: make it 160x50 for sure.
    subprocess.run(["tmux", "set-option", "-t", session, "window-size", "manual"], capture_output=True)
    subprocess.run(["tmux", "resize-window", "-t", session, "-x", "160", "-y", "50"], capture_output=True)
    screen = ""
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            screen = subprocess.run(["tmux", "capture-pane", "-p", "-t", session], capture_output=True,
                                    text=True).stdout
            tournaments = re.search(r"tournaments (\d+)", screen)
            if tournaments and int(tournaments.group(1)) > 0 and screen.count("evaluating") + screen.count("idle") >= 2:
                break
            time.sleep(0.5)
        else:
            size = subprocess.run(["tmux", "display", "-p", "-t", session, "#{window_width}x#{window_height}"],
                                  capture_output=True, text=True).stdout
            raise AssertionError(f"the dashboard did not show the farm ({size.strip()}):\n{screen}")
        assert re.search(r"-\d+-[01]\b", screen), "the worker ids (host-pid-index)"
        assert "population" in screen and "[ ] latest tournament" in screen
        assert "Traceback" not in screen
        subprocess.run(["tmux", "send-keys", "-t", session, "q"], check=True)
        for _ in range(40):
            screen = subprocess.run(["tmux", "capture-pane", "-p", "-t", session], capture_output=True, text=True).stdout
            if "dashboard-exit=" in screen:
                break
            time.sleep(0.25)
        assert "dashboard-exit=0" in screen and "Traceback" not in screen, screen
    finally:
        subprocess.run(["tmux", "kill-session", "-t", session], capture_output=True)

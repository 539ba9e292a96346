"""`evofarm web` in a real browser: a real farm, the web server, and headless Chromium driven by
Playwright. The page's terminal is drawn on a canvas, so what it shows is read from the bytes
the page receives on its websocket (the app's screen output), and its control is a key pressed
in the page."""

from __future__ import annotations

import json
import shutil
import subprocess
import time

import pytest

from evofarm.dashboard.widgets._grid import fitness_label

from .farm_helpers import EVOFARM, Proc, endpoint, experiment_file, free_port, server, workers

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# The flags this closed machine needs (its network refuses Chromium's background connections).
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]


def test_web_refuses_a_non_loopback_host_without_allow_remote():
    done = subprocess.run([EVOFARM, "web", "--host", "0.0.0.0", "--farm", "f"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "--allow-remote" in done.stderr


def test_web_says_when_its_port_is_taken(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        done = subprocess.run([EVOFARM, "web", "--port", str(s.getsockname()[1]), "--farm", "f"],
                              capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "a free port" in done.stderr and "serving" not in done.stdout


def status(port: int, farm: str) -> dict:
    done = subprocess.run([EVOFARM, "status", "--connect", endpoint(port), "--farm", farm, "--json"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.skipif(CHROMIUM is None, reason="no browser: `make browser` installs Debian's chromium (as root)")
def test_the_page_shows_the_farm_and_its_grid_and_a_key_pressed_in_it_pauses_the_farm(tmp_path):
    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    port, web_port, farm = free_port(), free_port(), "webfarm"
    exp = experiment_file(tmp_path, "exp", 'preset = "darwin-e16"\n')
    procs: list[Proc] = []
    try:
        server(procs, tmp_path, exp, farm, port)
        workers(procs, tmp_path, port, 1)
        web = Proc(["web", "--connect", endpoint(port), "--farm", farm, "--run-dir", str(tmp_path / farm),
                    "--port", str(web_port)], tmp_path, "web")
        procs.append(web)
        web.wait_for("serving the dashboard of farm webfarm on http://127.0.0.1:")
        url = f"http://127.0.0.1:{web_port}"
        screen = bytearray()
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
            page = browser.new_page(viewport={"width": 1600, "height": 1000})
            # The page asks for a web font; nothing but this machine's server answers here.
            page.route("**/*", lambda route: route.continue_() if route.request.url.startswith(url) else route.abort())
            page.on("websocket", lambda ws: ws.on(
                "framereceived", lambda f: screen.extend(f if isinstance(f, bytes) else f.encode())))
            page.goto(url)

            def shown(needle: bytes, timeout: float = 60.0) -> None:
                deadline = time.monotonic() + timeout
                while needle not in screen:
                    assert time.monotonic() < deadline, f"the page never showed {needle!r}"
                    page.wait_for_timeout(200)

            shown(farm.encode())
            deadline = time.monotonic() + 60
            while True:  # a fitness the farm holds, as its grid cell writes it
                cells = [c for c in status(port, farm)["cells"] if c.get("fitness") is not None]
                page.wait_for_timeout(1500)  # the page's next states
                if any(fitness_label(c["fitness"]).strip().encode() in screen for c in cells):
                    break
                assert time.monotonic() < deadline, "no grid value of the farm's reached the page"
            page.screenshot(path=str(tmp_path / "web.png"))
            assert (tmp_path / "web.png").stat().st_size > 10_000
            assert not status(port, farm)["paused"]
            page.mouse.click(800, 500)  # the terminal takes the keys
            page.keyboard.press("p")
            deadline = time.monotonic() + 30
            while not status(port, farm)["paused"]:
                assert time.monotonic() < deadline, "pressing p in the page did not pause the farm"
                time.sleep(0.5)
            browser.close()
    finally:
        for p in reversed(procs):
            p.kill()

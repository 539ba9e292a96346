"""Provides the worker spawner: N worker processes, restarted when they die, hang at start or
get stuck in an evaluation.

Children are started with the ``spawn`` method and open their own Zenoh session (a forked
child that touches a parent's session hangs, zenoh-notes.md). A child that has not registered
(opened its session and declared itself) within ``register_timeout_s`` is killed and restarted,
as the seed's server restarted a Webots instance that did not report back within 40 s. A child
whose evaluation makes no progress (no frame) for ``stuck_timeout_s`` is killed and restarted,
as the seed killed and relaunched a Webots instance that stopped answering pings: PyBullet
holds the GIL while it steps, so a stuck simulation cannot be stopped from inside the process,
and without this a stuck child would hold its slot for good. Its session closes with it, so
the server requeues its tasks at once. On SIGTERM or Ctrl-C the spawner asks every child to
stop (each hands its task back) and waits.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import signal
import time
from dataclasses import dataclass
from typing import Any

import zenoh

from evofarm.common.errors import EvofarmError
from evofarm.net.session import DEFAULT_CONNECT, WAIT_NOTICE_S, endpoints_of, make_config, open_session

log = logging.getLogger("evofarm.worker")

REGISTER_TIMEOUT_S = 40.0
STUCK_TIMEOUT_S = 20.0  # the seed's ping timeout; a frame takes about a millisecond
STOP_WAIT_S = 15.0


def child_main(conn: dict[str, Any], worker_id: str, farm: str | None, once: bool, registered, heartbeat=None) -> None:
    """Entry point of one worker process (spawned: a fresh interpreter)."""
    import sys

    from evofarm.net.logs import setup_logging

    from .client import Worker

    if conn.get("log_file"):  # a dashboard owns the terminal: everything this process says goes there
        os.dup2(os.open(conn["log_file"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644), 2)
    setup_logging(conn.get("log_level", "INFO"))
    # PyBullet's C code prints engine warnings on stdout; a worker's stdout carries nothing of ours.
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
    _die_with_parent(conn.get("spawner_pid"))
    worker = session = None
    asked = []

    def stop(signum, frame):
        asked.append(signum)
        if worker is not None:
            worker.stopping = True

    # While the session waits for its router, zenoh.open does not return to Python, so no handler
    # of ours could run: the default action stops the process (it holds nothing yet).
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    status = 1
    try:
        session = open_session(_child_config(conn), "worker", wait_notice_s=None)  # the spawner says it once for all
        signal.signal(signal.SIGTERM, stop)  # from now on a stop hands the tasks back first
        signal.signal(signal.SIGINT, stop)
        worker = Worker(session, worker_id, farm, once, ack_log=conn.get("ack_log"), prefetch=conn.get("prefetch", 1),
                        heartbeat=heartbeat)
        worker.stopping = bool(asked)
        status = worker.run(registered=registered.set)
    except Exception as err:
        log.error("worker %s stopped: %s", worker_id, err)
    finally:
        if worker is not None:
            worker.close()
        if session is not None:
            session.close()  # without it the interpreter hangs at exit (zenoh-notes.md)
    sys.stdout.flush()
    os._exit(status)


def _die_with_parent(spawner_pid: int | None) -> None:
    """A worker process gets SIGTERM when its spawner dies (killed with -9 too): Linux's parent-death
    signal. If the spawner is gone already, the process ends here."""
    import ctypes
    import sys

    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):
            pass
    if spawner_pid is not None and os.getppid() != spawner_pid:
        os._exit(1)


def _child_config(conn: dict[str, Any]) -> zenoh.Config:
    return make_config("client", conn.get("connect"), None, conn.get("zenoh_config"), default_connect=[DEFAULT_CONNECT])


@dataclass
class _Slot:
    index: int
    proc: Any = None
    registered: Any = None
    started: float = 0.0
    restarts: int = 0
    finished: bool = False
    heartbeat: Any = None  # shared with the child (see Worker.heartbeat)
    beat_seen: int = 0
    still_s: float = 0.0  # how long the heartbeat has stood still in an evaluation, in the spawner's time


class Spawner:
    """Keeps ``procs`` worker processes running.

    Args:
        conn: connection settings for the children (``connect`` endpoints, ``zenoh_config``).
        procs: how many worker processes.
        farm: restrict the workers to one farm.
        once: workers exit when their farm(s) finish; the spawner exits when all have.
        id_prefix: worker ids are ``<prefix>-<index>``.
        stuck_timeout_s: an evaluation with no progress this long gets its process killed and
            restarted; None: never.
        give_up_s: with ``once``, no process has reached a router this long: the spawner stops
            with an error (a scripted run must end); None: it waits for one as long as it takes.
    """

    def __init__(self, conn: dict[str, Any], procs: int, farm: str | None = None, once: bool = False,
                 id_prefix: str = "w", register_timeout_s: float = REGISTER_TIMEOUT_S,
                 stuck_timeout_s: float | None = STUCK_TIMEOUT_S, give_up_s: float | None = None):
        self.conn, self.procs, self.farm, self.once = conn, procs, farm, once
        self.give_up_s = give_up_s
        self.id_prefix, self.register_timeout_s, self.stuck_timeout_s = id_prefix, register_timeout_s, stuck_timeout_s
        self.ctx = mp.get_context("spawn")
        self.slots = [_Slot(i) for i in range(procs)]
        self.stopping = False
        self.restarts = 0
        self._checked = time.monotonic()
        self._waiting_said = False  # "waiting for a router", said once per spawner

    def _start(self, slot: _Slot) -> None:
        slot.registered = self.ctx.Event()
        slot.heartbeat = self.ctx.RawValue("q", 0)
        slot.beat_seen, slot.still_s = 0, 0.0
        wid = f"{self.id_prefix}-{slot.index}"
        slot.proc = self.ctx.Process(target=child_main, name=f"evofarm-worker-{slot.index}",
                                     args=({**self.conn, "spawner_pid": os.getpid()}, wid, self.farm, self.once,
                                           slot.registered, slot.heartbeat))
        slot.proc.start()
        slot.started = time.monotonic()

    def start(self) -> None:
        for slot in self.slots:
            self._start(slot)
        log.info("started %d worker process(es) for %s, connecting to %s", self.procs,
                 f"farm {self.farm}" if self.farm else "every farm on the router", self._router())

    def _router(self) -> str:
        """Where the children connect (for log lines)."""
        return ", ".join(endpoints_of(_child_config(self.conn), "connect")) or "the configured endpoints"

    def check(self) -> bool:
        """Restarts dead, unregistered or stuck children; returns False once every child has finished."""
        now = time.monotonic()
        # Time the children had to make progress: at most a second a check, so that a spawner
        # stopped with its children (Ctrl-Z) and resumed finds none of them stuck.
        step, self._checked = min(max(0.0, now - self._checked), 1.0), now
        if (not self._waiting_said and not any(s.registered.is_set() for s in self.slots)
                and now - min(s.started for s in self.slots) > WAIT_NOTICE_S):
            self._waiting_said = True
            log.warning("no worker process has reached a router yet: waiting for one at %s (%s)", self._router(),
                        f"giving up after {self.give_up_s:g} s" if self.once and self.give_up_s else "Ctrl-C stops")
        if (self.once and self.give_up_s and not any(s.registered.is_set() for s in self.slots)
                and now - min(s.started for s in self.slots) > self.give_up_s):
            raise EvofarmError(f"no worker process reached a router at {self._router()} within "
                               f"{self.give_up_s:g} s; --once gives up")
        for slot in self.slots:
            if slot.finished or self.stopping:
                continue
            proc = slot.proc
            if not proc.is_alive():
                code = proc.exitcode
                if code == 0 and self.once:
                    slot.finished = True
                    continue
                self._restart(slot, f"exited with status {code}")
            elif (why := self._hung(slot, now, step)) is not None:
                proc.kill()
                proc.join(5)
                self._restart(slot, why)
        return not all(s.finished for s in self.slots)

    def _hung(self, slot: _Slot, now: float, step: float) -> str | None:
        """Why a live child must be killed, or None: it has not registered in time, or it is in
        an evaluation whose heartbeat has not moved for stuck_timeout_s."""
        if not slot.registered.is_set():
            if now - slot.started > self.register_timeout_s:
                # Mostly a router that is not there yet (a session waits for it): say where it was looked for.
                return (f"did not register within {self.register_timeout_s:g} s "
                        f"(is a router reachable at {self._router()}?)")
            return None
        beat = slot.heartbeat.value
        if self.stuck_timeout_s is None or beat == 0 or beat != slot.beat_seen:
            slot.beat_seen, slot.still_s = beat, 0.0
            return None
        slot.still_s += step
        if slot.still_s > self.stuck_timeout_s:
            return f"made no progress in its evaluation for {self.stuck_timeout_s:g} s (a stuck simulation?): killed it"
        return None

    def _restart(self, slot: _Slot, why: str) -> None:
        slot.restarts += 1
        self.restarts += 1
        log.warning("worker %s-%d %s: restarting it (restart %d)", self.id_prefix, slot.index, why, slot.restarts)
        if slot.restarts > 3:
            time.sleep(min(5.0, 0.5 * slot.restarts))  # a crash loop should not spin
        self._start(slot)

    def terminate(self) -> None:
        """Asks every child to hand back its task and exit (SIGTERM)."""
        self.stopping = True
        for slot in self.slots:
            if slot.proc is not None and slot.proc.is_alive():
                slot.proc.terminate()

    def any_alive(self) -> bool:
        return any(s.proc is not None and s.proc.is_alive() for s in self.slots)

    def stop(self) -> None:
        """Asks every child to hand back its task and exit; kills what does not."""
        self.terminate()
        deadline = time.monotonic() + STOP_WAIT_S
        for slot in self.slots:
            if slot.proc is not None:
                slot.proc.join(max(0.0, deadline - time.monotonic()))
                if slot.proc.is_alive():
                    slot.proc.kill()
                    slot.proc.join(5)

    def pids(self) -> list[int]:
        return [s.proc.pid for s in self.slots if s.proc is not None and s.proc.is_alive()]


def run_spawner(spawner: Spawner) -> int:
    """The `evofarm worker` loop: start, watch, stop on a signal. Returns the exit status."""
    interrupted = {"sig": None}

    def on_signal(signum, frame):
        interrupted["sig"] = signum

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        spawner.start()
        while interrupted["sig"] is None and spawner.check():
            time.sleep(0.2)
    finally:
        spawner.stop()
        for s, handler in old.items():
            signal.signal(s, handler)
    if interrupted["sig"] == signal.SIGINT:
        return 130
    return 0

"""Provides the farm's commands: `evofarm server`, `worker`, `run` and `status`."""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, TextIO

from evofarm.common.errors import ConfigError
from evofarm.exit_codes import ExitStatus
from evofarm.flags import add_connection_flags
from evofarm.net.session import (
    DEFAULT_LISTEN,
    client_endpoints,
    endpoints_of,
    is_loopback,
    make_config,
    open_session,
)
from evofarm.worker.spawner import STUCK_TIMEOUT_S


def add_run_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("experiment", help="preset name, TOML file, or a run directory to resume")
    p.add_argument("--run-dir", type=Path, help="run directory (default runs/<farm>)")
    p.add_argument("--farm", help="the run's name on the router (default: the run directory's name)")
    p.add_argument("--seed", type=int, help="RNG seed (default: the experiment's, or drawn and stored)")
    p.add_argument("--max-evaluations", type=int, metavar="N", help="stop after N evaluations")
    p.add_argument("--max-tournaments", type=int, metavar="N", help="stop after N tournaments")
    p.add_argument("--beyond-loopback", action="store_true",
                   help="its router is reached from other machines (a study's router on 0.0.0.0): farm.audit = auto audits")
    p.add_argument("--from", dest="from_run", type=Path, metavar="RUN_DIR",
                   help="start from this run's last population (evolution.init = 'run': incremental evolution)")


def add_parsers(sub) -> None:
    p = sub.add_parser("server", help="the evolution server (by default also the Zenoh router)")
    add_run_flags(p)
    add_connection_flags(p, listen_default=DEFAULT_LISTEN)
    p.set_defaults(func=cmd_server)

    p = sub.add_parser("run", help="server + embedded router + local workers")
    add_run_flags(p)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="local worker processes (default: the number of cores)")
    p.add_argument("--no-dashboard", action="store_true", help="plain progress lines, even in a terminal")
    add_connection_flags(p, listen_default=DEFAULT_LISTEN)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("worker", help="evaluation worker processes")
    p.add_argument("--procs", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="worker processes (default: the number of cores)")
    p.add_argument("--farm", help="serve only this farm (default: every farm on the router)")
    p.add_argument("--once", action="store_true", help="exit when the farm(s) served are done, or when no router "
                                                       "is reached within --give-up seconds")
    p.add_argument("--give-up", type=float, default=120.0, metavar="S",
                   help="with --once: exit with an error when no router is reached within S seconds (default 120)")
    p.add_argument("--ack-log", metavar="FILE", help="append a line per result the server acknowledged (an audit trail)")
    p.add_argument("--prefetch", type=int, default=1, metavar="N",
                   help="tasks each process holds beyond a batch, to evaluate while the next ones come (default 1; 0 = none)")
    p.add_argument("--stuck-timeout", type=float, default=STUCK_TIMEOUT_S, metavar="S",
                   help="kill and restart a process whose evaluation makes no progress for S seconds, a stuck "
                        f"simulation (default {STUCK_TIMEOUT_S:g}; 0 = never)")
    add_connection_flags(p)
    p.set_defaults(func=cmd_worker)

    p = sub.add_parser("router", help="a standalone Zenoh router (for machines without zenohd)")
    add_connection_flags(p, listen_default=DEFAULT_LISTEN)
    p.add_argument("--config", dest="zenoh_config_alias", type=Path, metavar="FILE", help="same as --zenoh-config")
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("status", help="a farm's state")
    p.add_argument("--farm", help="the farm (default: the only one on the router)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_connection_flags(p)
    p.set_defaults(func=cmd_status)


def _positive(name: str, value: int | None) -> None:
    if value is not None and value < 1:
        raise ConfigError(name, value, "a whole number >= 1")


# ---- server and run ------------------------------------------------------------------------


def _plan(args: argparse.Namespace):
    """Checks the flags and the experiment, and returns what makes the run (a new run directory,
    or the resumed one). Nothing here takes a port or writes a file: a mistake is said before
    the server opens its session, whatever listens where it would."""
    from evofarm.robots import load
    from evofarm.server.runner import (check_farm_name, check_new_run_dir, is_run_dir, new_run, population_of_run,
                                       resume_run)
    from evofarm.server.selection import STRATEGIES

    for name in ("max_evaluations", "max_tournaments", "workers"):
        _positive("--" + name.replace("_", "-"), getattr(args, name, None))
    if args.farm is not None:
        check_farm_name(args.farm)
    if is_run_dir(args.experiment):
        if args.run_dir is not None or args.seed is not None or args.from_run is not None:
            raise ConfigError("--run-dir/--seed/--from", args.experiment, "not with a run directory (it resumes as it was)")
        return lambda: resume_run(Path(args.experiment), args.farm, args.max_evaluations, args.max_tournaments)
    if Path(args.experiment).is_dir():
        raise ConfigError("EXPERIMENT", args.experiment, "a preset, a TOML file or a run directory (with experiment.toml)")
    exp = load(args.experiment)
    if args.from_run is not None:
        if not is_run_dir(args.from_run):
            raise ConfigError("--from", str(args.from_run), "a run directory (with experiment.toml)")
        exp = replace(exp, evolution=replace(exp.evolution, init="run", init_run=str(args.from_run)))
    STRATEGIES.lookup(exp.evolution.strategy)
    check_new_run_dir(args.run_dir)
    first = population_of_run(exp) if exp.evolution.init == "run" else None
    return lambda: new_run(exp, args.run_dir, args.farm, args.seed, args.max_evaluations, args.max_tournaments,
                           first=first)


class Progress:
    """One progress line: rewritten in place on a terminal, a line every 10 s otherwise."""

    def __init__(self, out: TextIO):
        self.out, self.tty = out, out.isatty()
        self.last = 0.0
        self.last_evals, self.last_t = 0, time.monotonic()
        self.first: tuple[int, float] | None = None  # (evaluations, time) of the first line
        self.rate = 0.0

    def tick(self, status: Callable[[], dict[str, Any]], force: bool = False) -> None:
        """A line now and then, from the farm's status (asked for only then); ``force``: the last
        line, whose rate is this session's mean (the time since the line before may hold no
        result: it read "eval/s 0.0" at every Ctrl-C). The first line has no rate yet (it read
        a resumed run's evaluations over ~0 s)."""
        now = time.monotonic()
        if not force and now - self.last < (1.0 if self.tty else 10.0):
            return
        s = status()
        evaluations = s["evaluations"]
        if self.first is None:  # no interval yet (a resumed run starts with its evaluations done)
            self.first, self.rate = (evaluations, now), 0.0
        elif force and now > self.first[1]:
            self.rate = (evaluations - self.first[0]) / (now - self.first[1])
        elif now > self.last_t:
            self.rate = (evaluations - self.last_evals) / (now - self.last_t)
        self.last, self.last_evals, self.last_t = now, evaluations, now
        live = sum(1 for w in s["workers"] if w["state"] in ("idle", "evaluating"))
        best = (s["best"] or {}).get("fitness")
        line = (f"{s['unit']} {s['tournaments']}  evaluations {evaluations}  best "
                f"{'-' if best is None else f'{best:.3f}'}  eval/s {self.rate:.1f}  workers {live}  "
                f"pending {s['pending']}  in flight {s['in_flight']}")
        if self.tty:
            self.out.write("\r" + line + "\x1b[K")
        else:
            self.out.write(line + "\n")
        self.out.flush()

    def done(self) -> None:
        if self.tty:
            self.out.write("\n")


def _serve(args: argparse.Namespace, out: TextIO, mode: str, listen, connect, spawner=None,
           dashboard: bool = False) -> int:
    """Serves a run. ``listen``/``connect`` are the flags (None: the configuration file's, or the defaults)."""
    from evofarm.net.logs import setup_logging
    from evofarm.server.service import FarmService, ServiceSettings
    from evofarm.worker.spawner import STOP_WAIT_S

    setup_logging()
    conf = make_config(mode, connect, listen, args.zenoh_config,
                       default_listen=[DEFAULT_LISTEN] if mode == "router" else None)
    listen, connect = endpoints_of(conf, "listen"), endpoints_of(conf, "connect")
    make_run = _plan(args)
    # The session before the run directory: a port in use must not leave one that holds no run.
    session = open_session(conf, "server")
    try:
        run = make_run()
    except BaseException:
        session.close()
        raise
    f = run.experiment.farm
    run.scheduler.audit_tolerance = f.audit_tolerance
    beyond = getattr(args, "beyond_loopback", False) or not all(map(is_loopback, listen + connect))
    run.scheduler.audit = f.audit == "on" or (f.audit == "auto" and beyond)
    if run.scheduler.audit:
        logging.getLogger("evofarm.server").info(
            "a result that would be the best counts once a second worker agrees (farm.audit = %s)", f.audit)
    token = run.store.control_token()
    service = FarmService(session, run.farm, run.experiment, run.scheduler, run.store, run.journal,
                          ServiceSettings(ping_interval_s=f.ping_interval_s, long_poll_s=f.long_poll_s,
                                          checkpoint_max_s=f.checkpoint_s),
                          control_token=token)
    for note in run.notes or []:
        run.scheduler.event(time.monotonic(), note)
    interrupted = {}

    def on_signal(signum, frame):
        interrupted["sig"] = signum
        service.stop_requested.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    progress = Progress(out)
    where = ", ".join(listen or connect or [])
    last_check = 0.0
    app = None

    def tick() -> None:
        nonlocal last_check
        if app is None:
            progress.tick(lambda: service.status(time.monotonic()))
        if spawner is not None and time.monotonic() - last_check > 0.5:
            last_check = time.monotonic()
            spawner.check()

    ended: dict[str, str] = {}
    thread = None
    try:
        if dashboard:  # a dashboard owns the terminal: logs go to the run directory
            setup_logging(file=str(run.store.path / "server.log"))
            if spawner is not None:
                spawner.conn["log_file"] = str(run.store.path / "workers.log")
        service.start()
        # Once the farm's keys are declared: who waits for this line (a script, the tests) may ask at once.
        out.write(f"farm {run.farm}: {run.experiment.summary()}\nrun directory {run.store.path}; "
                  f"{'listening on' if mode == 'router' else 'connected to'} {where}\n"
                  f"control token in {run.store.token_file}\n")
        out.flush()
        if spawner is not None:
            spawner.start()
        if dashboard:
            thread = threading.Thread(target=lambda: ended.update(reason=service.serve(on_tick=tick)),
                                      name="farm-service", daemon=True)
            thread.start()
            app = _embedded_dashboard(args, run, token, listen, thread)
            app.run()
            if app.interrupted:
                interrupted["sig"] = signal.SIGINT
                service.stop_requested.set()
            elif thread.is_alive():
                out.write(f"dashboard closed; the run goes on (Ctrl-C stops it; logs in {run.store.path})\n")
            app = None
            while thread.is_alive():
                thread.join(0.2)  # the main thread stays free for signal handlers
            reason = ended.get("reason", "stopped")
        else:
            reason = service.serve(on_tick=tick)
    finally:
        # Each step is tried even when one before it raises (a plug-in's bug in the server's loop
        # raises again here): the workers stop and the session closes, or Zenoh's threads would
        # keep the process alive after its traceback.
        try:
            if thread is not None and thread.is_alive():  # the dashboard failed: one thread serves from here
                service.stop_requested.set()
                thread.join()
            progress.tick(lambda: service.status(time.monotonic()), force=True)
            progress.done()
            if spawner is not None:  # local workers hand their tasks back while the server still answers
                spawner.terminate()
                try:
                    service.serve_while(spawner.any_alive, STOP_WAIT_S)
                finally:
                    spawner.stop()
            service.close()  # final checkpoint
        finally:
            run.journal.close()
            session.close()
            for s, handler in old.items():
                signal.signal(s, handler)
    if interrupted:
        out.write(f"farm {run.farm} stopped by signal; run directory {run.store.path}\n")
        return ExitStatus.CTRL_C
    out.write(f"farm {run.farm} finished: {reason}; run directory {run.store.path}\n")
    return ExitStatus.SUCCESS


def _embedded_dashboard(args, run, token: str, listen, thread):
    """The dashboard of `evofarm run`: a client of the run's own router, like any other."""
    from evofarm.dashboard.app import DashboardApp
    from evofarm.dashboard.link import FarmLink

    endpoints = client_endpoints(listen)
    link = FarmLink(make_config("client", endpoints, None, args.zenoh_config), token)
    app = DashboardApp(link, run.farm, where=", ".join(endpoints))
    app.ends_with = thread
    return app


def cmd_server(args: argparse.Namespace, out: TextIO) -> int:
    mode = "client" if args.connect and not args.listen else "router"
    return _serve(args, out, mode, args.listen, args.connect)


def cmd_run(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.worker.spawner import Spawner

    listen = args.listen or [DEFAULT_LISTEN]
    conn = {"connect": client_endpoints(listen), "zenoh_config": args.zenoh_config}
    spawner = Spawner(conn, args.workers, farm=None, id_prefix=f"{socket.gethostname()}-{os.getpid()}")
    dashboard = not args.no_dashboard and out.isatty() and sys.stdin.isatty()
    return _serve(args, out, "router", listen, args.connect, spawner=spawner, dashboard=dashboard)


# ---- worker ----------------------------------------------------------------------------------


def cmd_worker(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.net.logs import setup_logging
    from evofarm.server.runner import check_farm_name
    from evofarm.worker.spawner import Spawner, run_spawner

    setup_logging()
    _positive("--procs", args.procs)
    if args.farm is not None:
        check_farm_name(args.farm)
    make_config("client", args.connect, None, args.zenoh_config)  # refuse a bad config before spawning
    if args.prefetch < 0:
        raise ConfigError("--prefetch", args.prefetch, "a whole number >= 0")
    if not args.stuck_timeout >= 0:  # (NaN too)
        raise ConfigError("--stuck-timeout", args.stuck_timeout, "seconds >= 0 (0 = never)")
    conn = {"connect": args.connect, "zenoh_config": args.zenoh_config, "ack_log": args.ack_log,
            "prefetch": args.prefetch}
    if not args.give_up > 0:
        raise ConfigError("--give-up", args.give_up, "seconds > 0")
    spawner = Spawner(conn, args.procs, args.farm, args.once, id_prefix=f"{socket.gethostname()}-{os.getpid()}",
                      stuck_timeout_s=args.stuck_timeout or None, give_up_s=args.give_up)
    return run_spawner(spawner)


# ---- router ----------------------------------------------------------------------------------


def cmd_router(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.net.logs import setup_logging

    setup_logging()
    conf = make_config("router", args.connect, args.listen, args.zenoh_config or args.zenoh_config_alias,
                       default_listen=[DEFAULT_LISTEN])
    listen = endpoints_of(conf, "listen")
    session = open_session(conf, "router")
    stop = {"sig": None}

    def on_signal(signum, frame):
        stop["sig"] = signum

    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, on_signal)
    out.write(f"router listening on {', '.join(listen)}\n")
    out.flush()
    try:
        while stop["sig"] is None:
            time.sleep(0.2)
    finally:
        session.close()
    return ExitStatus.SUCCESS if stop["sig"] == signal.SIGTERM else ExitStatus.CTRL_C


# ---- status ----------------------------------------------------------------------------------


def cmd_status(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.dashboard_commands import check_farm_flag, client_config, one_farm
    from evofarm.dashboard.link import FarmLink

    check_farm_flag(args)
    link = FarmLink(client_config(args, wait=False), what="status command")
    link.open()
    try:
        link.farm = one_farm(link, args.farm)
        status = link.full_status()
    finally:
        link.close()
    if args.json:
        out.write(json.dumps(status) + "\n")
    else:
        out.write(_format_status(status))
    return ExitStatus.SUCCESS


def _format_status(s: dict[str, Any]) -> str:
    best = s.get("best")
    best_text = "-" if best is None else f"{best['fitness']:.4f} (id {best['id']})"  # as replay prints it
    lines = [
        f"farm {s['farm']} ({s['experiment']}){' finished: ' + s['finished'] if s.get('finished') else ''}",
        f"evaluations {s['evaluations']}  {s.get('unit', 'tournaments')} {s['tournaments']}  pending {s['pending']}  "
        f"in flight {s['in_flight']}  best {best_text}",
        f"workers ({len(s['workers'])}):",
    ]
    archive = s.get("archive")
    if archive is not None:
        lines.insert(2, f"archive: {archive['elites']} elites of {archive['cells']} cells (coverage "
                        f"{100 * archive['coverage']:.1f} %)  QD-score {archive['qd_score']:.4g}")
    if s.get("journal_error"):
        lines.insert(1, f"JOURNAL CANNOT BE WRITTEN: {s['journal_error']} (no work handed out, nothing acknowledged)")
    for w in s["workers"]:
        pong = "-" if w["last_pong_s"] is None else f"{w['last_pong_s']:.1f} s"
        lines.append(f"  {w['id']:<30} {w['host']:<16} {w['state']:<10} evaluations {w['evaluations']:<6} "
                     f"last pong {pong}")
    return "\n".join(lines) + "\n"

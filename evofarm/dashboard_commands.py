"""Provides `evofarm dashboard` (the Textual app, SPEC 7) and `evofarm control` (the same
controls from a shell: pause, resume, drain, undrain, checkpoint, stop)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TextIO

from evofarm.common import wire
from evofarm.common.errors import ConfigError, EvofarmError
from evofarm.exit_codes import ExitStatus
from evofarm.zenoh_session import DEFAULT_CONNECT, add_connection_flags, endpoints_of, make_config


def add_token_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--token", help="the run's control token (default: read from the run directory)")
    p.add_argument("--run-dir", type=Path, metavar="DIR",
                   help="the run directory whose control.token to use (default runs/<farm> if it exists)")


def add_parsers(sub) -> None:
    p = sub.add_parser("dashboard", help="the terminal dashboard of a farm")
    p.add_argument("--farm", help="the farm (default: the only one on the router, or pick one)")
    add_token_flags(p)
    add_connection_flags(p)
    p.set_defaults(func=cmd_dashboard)

    p = sub.add_parser("control", help="pause, resume, drain, undrain, checkpoint or stop a farm")
    p.add_argument("action", choices=wire.CONTROL_ACTIONS)
    p.add_argument("host", nargs="?", help="the machine to drain or undrain (its host name)")
    p.add_argument("--farm", help="the farm (default: the only one on the router)")
    add_token_flags(p)
    add_connection_flags(p)
    p.set_defaults(func=cmd_control)


def resolve_token(args: argparse.Namespace, farm: str | None) -> str | None:
    """--token, else the run directory's control.token (given, or runs/<farm> here)."""
    from evofarm.server.run_store import RunStore

    if args.token:
        return args.token
    candidates = [args.run_dir] if args.run_dir is not None else ([Path("runs") / farm] if farm else [])
    for run_dir in candidates:
        path = RunStore(run_dir).token_file
        if path.is_file():
            try:
                return path.read_text().strip() or None
            except OSError as err:
                raise ConfigError("--run-dir", str(run_dir), f"a run directory whose control.token is readable ({err})")
        if args.run_dir is not None:
            raise ConfigError("--run-dir", str(run_dir), "a run directory holding control.token")
    return None


def client_config(args: argparse.Namespace, wait: bool):
    """A client configuration; ``wait=False`` fails at once when the router is not there."""
    conf = make_config("client", args.connect, None, args.zenoh_config, default_connect=[DEFAULT_CONNECT])
    if not wait:
        conf.insert_json5("connect/timeout_ms", "3000")
        conf.insert_json5("connect/exit_on_failure", "true")
    return conf


def check_farm_flag(args: argparse.Namespace) -> None:
    """A --farm is a name, never a key pattern (``*`` would reach every farm)."""
    from evofarm.server.runner import check_farm_name

    if args.farm is not None:
        check_farm_name(args.farm)


def one_farm(link, farm: str | None) -> str:
    """The farm named, or the only one on the router."""
    if farm is not None:
        return farm
    farms = link.farms()
    if not farms:
        raise EvofarmError("no farm found on the router")
    if len(farms) > 1:
        raise ConfigError("--farm", None, "one of " + ", ".join(farms) + " (several farms share this router)")
    return farms[0]


def cmd_dashboard(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.server.dashboard.app import DashboardApp
    from evofarm.server.dashboard.link import FarmLink
    check_farm_flag(args)
    if not (out.isatty() and sys.stdin.isatty()):
        raise EvofarmError("the dashboard needs a terminal (use `evofarm status` in scripts)")
    token = resolve_token(args, args.farm)
    conf = client_config(args, wait=True)
    link = FarmLink(conf, token)
    app = DashboardApp(link, args.farm, where=", ".join(endpoints_of(conf, "connect")))
    app.run()
    return ExitStatus.SUCCESS


def cmd_control(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.server.dashboard.link import FarmLink

    check_farm_flag(args)
    if args.action in ("drain", "undrain") and not args.host:
        raise ConfigError("HOST", None, f"the machine to {args.action} (a host name from `evofarm status`)")
    link = FarmLink(client_config(args, wait=False), what="control command")
    link.open()
    try:
        link.farm = one_farm(link, args.farm)
        link.token = resolve_token(args, link.farm)
        out.write(f"{link.farm}: {link.control(args.action, args.host)}\n")
    finally:
        link.close()
    return ExitStatus.SUCCESS

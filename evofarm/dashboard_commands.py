"""Provides `evofarm dashboard` (the Textual app, SPEC 7), `evofarm web` (the same app served to
browsers by textual-serve) and `evofarm control` (the same controls from a shell: pause, resume,
drain, undrain, checkpoint, stop)."""

from __future__ import annotations

import argparse
import ipaddress
import os
import shlex
import sys
from pathlib import Path
from typing import TextIO

from evofarm.common import wire
from evofarm.common.errors import ConfigError, EvofarmError
from evofarm.exit_codes import ExitStatus
from evofarm.flags import add_connection_flags
from evofarm.net.session import DEFAULT_CONNECT, endpoints_of, make_config


TOKEN_ENV = "EVOFARM_CONTROL_TOKEN"  # how `evofarm web` hands the token to its dashboards (not argv: ps shows that)


def add_token_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--token", help=f"the run's control token (default: ${TOKEN_ENV}, else the run directory's)")
    p.add_argument("--run-dir", type=Path, metavar="DIR",
                   help="the run directory whose control.token to use (default runs/<farm> if it exists)")


def add_parsers(sub) -> None:
    p = sub.add_parser("dashboard", help="the terminal dashboard of a farm")
    p.add_argument("--farm", help="the farm (default: the only one on the router, or pick one)")
    add_token_flags(p)
    add_connection_flags(p)
    p.add_argument("--served", action="store_true", help=argparse.SUPPRESS)  # a page of `evofarm web`
    p.set_defaults(func=cmd_dashboard)

    p = sub.add_parser("web", help="serve the dashboard of a farm to browsers")
    p.add_argument("--farm", help="the farm (default: the only one on the router, or pick one in the page)")
    add_token_flags(p)
    add_connection_flags(p)
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8000, help="port to serve on (default 8000)")
    p.add_argument("--public-url", metavar="URL",
                   help="the address browsers use, behind a reverse proxy (default http://HOST:PORT)")
    p.add_argument("--allow-remote", action="store_true",
                   help="allow a --host other browsers can reach (anyone reaching it has the farm's controls)")
    p.set_defaults(func=cmd_web)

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
    if os.environ.get(TOKEN_ENV):
        return os.environ[TOKEN_ENV]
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
    from evofarm.dashboard.app import DashboardApp
    from evofarm.dashboard.link import FarmLink
    check_farm_flag(args)
    if not args.served and not (out.isatty() and sys.stdin.isatty()):
        raise EvofarmError("the dashboard needs a terminal (use `evofarm status` in scripts)")
    token = resolve_token(args, args.farm)
    conf = client_config(args, wait=True)
    link = FarmLink(conf, token)
    app = DashboardApp(link, args.farm, where=", ".join(endpoints_of(conf, "connect")))
    app.run()
    return ExitStatus.SUCCESS


def _loopback_host(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _check_free(host: str, port: int) -> None:
    """Fails before serving (and before saying so) when the port is taken."""
    import socket

    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host.strip("[]"), port))
    except OSError as err:
        raise ConfigError("--port", port, f"a free port on {host} ({err.strerror or err})") from None


def cmd_web(args: argparse.Namespace, out: TextIO) -> int:
    """Serves the terminal dashboard to browsers: each page runs `evofarm dashboard` (textual-serve)."""
    check_farm_flag(args)
    if not _loopback_host(args.host) and not args.allow_remote:
        raise ConfigError("--host", args.host, "a loopback address (127.0.0.1, ::1, localhost), or add --allow-remote "
                          "behind a reverse proxy with TLS and a password (docs/farm.md, \"The dashboard in a browser\")")
    if not 1 <= args.port <= 65535:
        raise ConfigError("--port", args.port, "a port number from 1 to 65535")
    try:
        from textual_serve.server import Server
    except ImportError:
        raise ConfigError("web", "textual-serve", "installed: pip install 'evofarm[web]'") from None
    _check_free(args.host, args.port)
    token = resolve_token(args, args.farm)
    if token:
        os.environ[TOKEN_ENV] = token  # the pages' dashboards inherit it
    command = [sys.executable, "-m", "evofarm", "dashboard", "--served"]
    for ep in args.connect or []:
        command += ["--connect", ep]
    if args.zenoh_config is not None:
        if not args.zenoh_config.is_file():
            raise ConfigError("--zenoh-config", str(args.zenoh_config), "an existing JSON5 file")
        command += ["--zenoh-config", str(args.zenoh_config.resolve())]
    if args.farm:
        command += ["--farm", args.farm]
    url = args.public_url or f"http://{args.host}:{args.port}"

    class Quiet(Server):
        async def on_startup(self, app) -> None:  # one line instead of textual-serve's banner
            what = f"farm {args.farm}" if args.farm else "the farm"
            out.write(f"serving the dashboard of {what} on {url} (Ctrl-C to stop)\n")
            out.flush()

    server = Quiet(shlex.join(command), host=args.host, port=args.port, title=f"evofarm {args.farm or ''}".strip(),
                   public_url=url)
    try:
        server.serve()
    except OSError as err:
        raise ConfigError("--port", args.port, f"a free port on {args.host} ({err.strerror or err})") from None
    return ExitStatus.SUCCESS


def cmd_control(args: argparse.Namespace, out: TextIO) -> int:
    from evofarm.dashboard.link import FarmLink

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

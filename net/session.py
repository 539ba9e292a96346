"""Provides Zenoh sessions made from connection settings (the command line's ``--connect``,
``--listen`` and ``--zenoh-config``: `evofarm.flags`). Sessions never use multicast scouting or
shared memory (zenoh-notes.md: shared memory bypassed the size cap and has a known query/reply
race), cap received messages, and clients keep retrying their router, so a restarted router is
rejoined by itself.
"""

from __future__ import annotations

import json
import logging
import re
import signal
import threading
from pathlib import Path

import zenoh

from evofarm.common.errors import ConfigError, EvofarmError
from evofarm.common.wire import MAX_MESSAGE

DEFAULT_PORT = 7447
DEFAULT_LISTEN = f"tcp/0.0.0.0:{DEFAULT_PORT}"
DEFAULT_CONNECT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
WAIT_NOTICE_S = 3.0  # a client still waiting for its router after this long says so
log = logging.getLogger("evofarm")
_RUST_LOCATION = re.compile(r"\s+at \S+\.rs:\d+\.?")
_JSON5_AT, _JSON5_WHAT = re.compile(r"-->\s*(\d+):(\d+)"), re.compile(r"^\s*=\s*(.+)$", re.M)
_SERDE_DEBUG = re.compile(r'msg: "(.*?)", location: Some\(Location \{ line: (\d+), column: (\d+) \}\)')


def make_config(mode: str, connect: list[str] | None = None, listen: list[str] | None = None,
                config_file: Path | None = None, default_connect: list[str] | None = None,
                default_listen: list[str] | None = None) -> zenoh.Config:
    """A Zenoh configuration for a router or a client.

    Endpoints come from the flags (``connect``, ``listen``), else from the configuration file,
    else from the defaults given (so a TLS file that names its ``tls/…`` endpoints is enough).

    Raises:
        ConfigError: the configuration file is missing or not valid JSON5, or an endpoint is bad.
    """
    if config_file is not None:
        if not config_file.is_file():
            raise ConfigError("--zenoh-config", str(config_file), "an existing JSON5 file")
        try:
            conf = zenoh.Config.from_file(str(config_file))
        except Exception as err:
            raise ConfigError("--zenoh-config", str(config_file),
                              f"a valid Zenoh JSON5 configuration ({zenoh_reason(err)})") from None
    else:
        conf = zenoh.Config()
    settings = {
        "mode": mode,
        "scouting/multicast/enabled": False,
        "transport/shared_memory/enabled": False,
        "transport/link/rx/max_message_size": MAX_MESSAGE * 2,
    }
    if mode == "client":
        settings["connect/timeout_ms"] = -1  # wait for the router instead of failing at once
        settings["connect/exit_on_failure"] = False
        settings["connect/retry"] = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
    for key, value in settings.items():
        conf.insert_json5(key, json.dumps(value))
    if config_file is not None:
        connect = connect or ([] if _has_endpoints(conf, "connect/endpoints") else None)
        listen = listen or ([] if _has_endpoints(conf, "listen/endpoints") else None)
    connect = default_connect if connect is None else connect
    listen = default_listen if listen is None else listen
    for key, endpoints in (("connect/endpoints", connect), ("listen/endpoints", listen)):
        if endpoints:
            for ep in endpoints:
                _check_endpoint("--" + key.split("/")[0], ep)
            conf.insert_json5(key, json.dumps(list(endpoints)))
    return conf


def _check_endpoint(flag: str, ep: str) -> None:
    """An endpoint of a flag: PROTO/HOST:PORT with a port from 1 to 65535 (a file's are Zenoh's to check)."""
    allowed = "an endpoint such as tcp/HOST:PORT or tls/HOST:PORT, the port from 1 to 65535"
    proto, _, address = ep.partition("/")
    if not proto or not address:
        raise ConfigError(flag, ep, allowed)
    if proto in ("tcp", "udp", "tls", "quic", "ws"):  # the ones with ports (unix sockets have none)
        port = address.rpartition(":")[2].split("#")[0].split("?")[0] if ":" in address else ""
        if not port.isdigit() or not 1 <= int(port) <= 65535:
            raise ConfigError(flag, ep, allowed)


def endpoints_of(conf: zenoh.Config, what: str) -> list[str]:
    """The ``connect`` or ``listen`` endpoints a configuration names (for messages to people)."""
    value = json.loads(conf.get_json(f"{what}/endpoints"))
    return value if isinstance(value, list) else []


def _has_endpoints(conf: zenoh.Config, key: str) -> bool:
    """Whether a loaded configuration names endpoints of its own (not Zenoh's built-in default)."""
    return json.loads(conf.get_json(key)) != json.loads(zenoh.Config().get_json(key))


def is_loopback(ep: str) -> bool:
    """Whether an endpoint reaches only this machine (tcp/127.0.0.1:7447, tcp/localhost:..., [::1], unix sockets)."""
    proto, _, addr = ep.partition("/")
    if proto.startswith("unixsock"):
        return True
    host = addr.rpartition(":")[0].strip("[]").split("#")[0]
    return host == "localhost" or host == "::1" or host.startswith("127.")


def client_endpoints(listen: list[str] | None) -> list[str]:
    """Where local clients connect to reach a router listening on ``listen``."""
    out = []
    for ep in listen or [DEFAULT_LISTEN]:
        proto, _, addr = ep.partition("/")
        host, _, port = addr.rpartition(":")
        if host in ("0.0.0.0", "[::]", ""):
            host = "127.0.0.1"
        out.append(f"{proto}/{host}:{port}")
    return out


def open_session(conf: zenoh.Config, what: str, wait_notice_s: float | None = WAIT_NOTICE_S) -> zenoh.Session:
    """Opens a session; a failure (port in use, bad certificate) becomes one clear error.

    A client waits for its router as long as it takes (`make_config`). Meanwhile it says so once
    after ``wait_notice_s`` (None: never), and a stop (Ctrl-C, SIGTERM) ends the process at
    once: nothing has started yet, and the wait never returns to Python to run a handler.
    """
    waits = json.loads(conf.get_json("connect/timeout_ms")) == -1
    notice = None
    if waits and wait_notice_s is not None:
        where = ", ".join(endpoints_of(conf, "connect")) or "the configured endpoints"
        notice = threading.Timer(wait_notice_s, log.warning, ("%s: waiting for a router at %s (Ctrl-C stops)", what, where))
        notice.daemon = True
        notice.start()
    handlers = {}
    if waits and threading.current_thread() is threading.main_thread():
        handlers = {sig: signal.signal(sig, signal.SIG_DFL) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return zenoh.open(conf)
    except Exception as err:
        reason = zenoh_reason(err)
        kind = EvofarmError
        if "Address already in use" in reason:  # mostly another farm's server, or a router, already there
            where = ", ".join(endpoints_of(conf, "listen")) or "the configured endpoints"
            raise ConfigError("--listen", where, "a free port: another server or router listens there (give this one "
                              "another port with --listen, or --connect to it); Zenoh: " + reason) from None
        elif "Unable to connect to any of" in reason:  # a client that does not wait (status, control, dashboard)
            reason, kind = _unreachable(conf), RouterUnreachable
        raise kind(f"cannot open the {what}'s Zenoh session: {reason}") from None
    finally:
        if notice is not None:
            notice.cancel()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


class RouterUnreachable(EvofarmError):
    """No router accepted a client's connection in time: none is there, or it refused this client."""


def _unreachable(conf: zenoh.Config) -> str:
    """Why a client could not connect, said to a person: nothing there, or (with TLS or a
    password) a router that refused this client."""
    where = endpoints_of(conf, "connect")
    secured = (any(not ep.startswith(("tcp/", "udp/")) for ep in where)
               or json.loads(conf.get_json("transport/auth/usrpwd/user")) is not None)
    hint = ("is a server or router running there, and do the certificates and credentials of --zenoh-config "
            "match it?" if secured else "is a server or router running there? --connect names another")
    return f"no router accepted a connection at {', '.join(where) or 'the configured endpoints'} ({hint})"


def zenoh_reason(err: Exception) -> str:
    """Zenoh's error text on one line, without the Rust source locations it carries ("...
    Timeout! at /root/.cargo/.../orchestrator.rs:388.": where in Zenoh, not what to change);
    a configuration error's drawing of the line, or its Rust debug form, becomes "<what> at
    line L, column C"."""
    text = _RUST_LOCATION.sub("", str(err)).strip()
    where, what, debug = _JSON5_AT.search(text), _JSON5_WHAT.search(text), _SERDE_DEBUG.search(text)
    if where and what:
        text = f"{what.group(1).strip()} at line {where.group(1)}, column {where.group(2)}"
    elif debug:
        text = f"{debug.group(1)} at line {debug.group(2)}, column {debug.group(3)}"
    return " ".join(text.split()).rstrip(".")

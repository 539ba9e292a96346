"""Provides the connection flags every command takes (``--connect``, ``--listen``,
``--zenoh-config``), defined once here; `evofarm.net.session` makes sessions of them."""

from __future__ import annotations

import argparse
from pathlib import Path

from evofarm.net.session import DEFAULT_CONNECT


def add_connection_flags(parser: argparse.ArgumentParser, listen_default: str | None = None) -> None:
    parser.add_argument("--connect", action="append", metavar="EP",
                        help=f"router endpoint to connect to (default {DEFAULT_CONNECT} for clients); repeatable")
    parser.add_argument("--listen", action="append", metavar="EP",
                        help="endpoint to listen on" + (f" (default {listen_default})" if listen_default else ""))
    parser.add_argument("--zenoh-config", metavar="FILE", type=Path,
                        help="Zenoh JSON5 configuration (TLS, authentication, access control)")

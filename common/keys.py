"""Provides the farm's key space (docs/protocol.md): every Zenoh key of a farm is made here.

Everything of a run lives under ``evofarm/<farm>/``; ``"*"`` as a farm or worker makes the
expression that matches every one (a fleet that serves all farms, the server watching its
workers' tokens).
"""

from __future__ import annotations

ROOT = "evofarm"
# The queryables a server declares, each named by its last segment.
QUERYABLES = ("task", "result", "experiment", "status", "control")


def of(farm: str, name: str) -> str:
    """``evofarm/<farm>/<name>``: task, result, experiment, status, control or state."""
    return f"{ROOT}/{farm}/{name}"


def server(farm: str = "*") -> str:
    """The server's liveliness token: the farm exists."""
    return f"{ROOT}/{farm}/server"


def alive(farm: str, worker: str = "*") -> str:
    """A worker's liveliness token on a farm: it is registered there."""
    return f"{ROOT}/{farm}/alive/{worker}"


def ping(farm: str, worker: str) -> str:
    """The worker's ping queryable (the server pings lease holders there)."""
    return f"{ROOT}/{farm}/ping/{worker}"


def farm_of(key: object) -> str:
    """The farm a key belongs to."""
    return str(key).split("/")[1]


def last(key: object) -> str:
    """A key's last segment (the worker of an ``alive`` or ``ping`` key)."""
    return str(key).rsplit("/", 1)[-1]

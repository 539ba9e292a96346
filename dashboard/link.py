"""Provides the dashboard's link to a farm: one Zenoh client session, the state feed, controls.

The server publishes its state on ``evofarm/<farm>/state`` at a bounded rate (SPEC 7), so any
number of dashboards cost it one message per period, never a poll each. The link subscribes to
that feed and to the server's liveliness token (presence), asks the ``status`` queryable once
after each (re)connection for the fuller event list, and sends controls with the run's token.
Zenoh callbacks only decode and hand over (``on_status``/``on_presence`` must be quick and
thread-safe: the app posts a message); the blocking calls run on the app's worker threads.
"""

from __future__ import annotations

import logging
from typing import Any, Callable

import zenoh

from evofarm.common import keys, wire
from evofarm.common.errors import EvofarmError, ValidationError

log = logging.getLogger("evofarm.dashboard")

QUERY_TIMEOUT_S = 5.0
OPEN_ATTEMPT_S = 2.0  # one attempt to reach the router (then again, until the user quits)


class FarmLink:
    """A client session watching one farm.

    Args:
        conf: a client configuration (the connection flags' `make_config`).
        token: the run's control token (None: the dashboard only watches).
        what: who opens it, for error messages.
    """

    def __init__(self, conf: zenoh.Config, token: str | None = None, what: str = "dashboard"):
        self.conf, self.token, self.what = conf, token, what
        self.session: zenoh.Session | None = None
        self.farm: str | None = None
        self._entities: list[Any] = []
        self.invalid = 0  # feed messages refused by validation

    def open(self, give_up: Callable[[], bool] | None = None) -> None:
        """Opens the session. With ``give_up``, tries again every few seconds until the router
        accepts it or ``give_up()`` says to stop (a dashboard quit while waiting must not hang);
        without, once, as the configuration says (`evofarm status` and `control` fail fast).

        Raises:
            EvofarmError: the session cannot be opened (and, with ``give_up``, it said to stop).
        """
        import json

        from evofarm.net.session import RouterUnreachable, open_session

        if give_up is None:
            self.session = open_session(self.conf, self.what)
            return
        # One attempt at a time, so the wait can be abandoned; once open, the session itself
        # reconnects after a router restart (connect/retry).
        self.conf.insert_json5("connect/timeout_ms", json.dumps(int(OPEN_ATTEMPT_S * 1000)))
        self.conf.insert_json5("connect/exit_on_failure", "true")
        while True:
            try:
                self.session = open_session(self.conf, self.what)
                return
            except RouterUnreachable:
                if give_up():
                    raise

    def farms(self) -> list[str]:
        """Farms whose server is on the router now."""
        replies = self.session.liveliness().get(keys.server(), timeout=2.0)
        return sorted({keys.farm_of(r.ok.key_expr) for r in replies if r.ok is not None})

    def watch(self, farm: str, on_status: Callable[[dict], None], on_presence: Callable[[bool], None]) -> None:
        """Follows one farm: its state feed and its server's presence."""
        self.farm = farm

        def feed(sample: zenoh.Sample) -> None:
            try:
                status = wire.decode(sample.payload.to_bytes(), "status")["status"]
                wire.check_status(status)
            except ValidationError as err:
                self.invalid += 1
                if self.invalid == 1 or self.invalid % 1000 == 0:  # a flood is one line, not one per message
                    log.warning("invalid state feed message ignored (%d so far): %s", self.invalid, err)
                return
            on_status(status)

        def presence(sample: zenoh.Sample) -> None:
            on_presence(sample.kind == zenoh.SampleKind.PUT)

        s = self.session
        self._entities.append(s.declare_subscriber(keys.of(farm, "state"), feed))
        self._entities.append(s.liveliness().declare_subscriber(keys.server(farm), presence, history=True))

    def status(self, events_after: int = 0, workers_from: int = 0) -> dict[str, Any]:
        """The server's status, with the page of workers from ``workers_from``.

        Raises:
            ValidationError: the reply is not a whole status.
            EvofarmError: no server answered.
        """
        status = self._ask("status", wire.encode("get_status", events_after=events_after, workers_from=workers_from),
                           "status")["status"]
        wire.check_status(status)
        return status

    def full_status(self) -> dict[str, Any]:
        """The status with every worker: its pages asked for in turn (a fleet that changes
        meanwhile may show a worker twice or not at all, as any listing of a moving fleet)."""
        status = self.status()
        workers = status["workers"]
        while len(workers) < status["workers_total"]:
            page = self.status(workers_from=len(workers))["workers"]
            if not page:
                break
            workers.extend(page)
        status["workers_total"] = len(workers)
        return status

    def control(self, action: str, host: str | None = None) -> str:
        """Sends one control; returns the server's answer.

        Raises:
            EvofarmError: no token, no server, or the server refused (its reason).
        """
        if not self.token:
            raise EvofarmError("no control token: pass --token or --run-dir (the run directory holds control.token)")
        fields = {"action": action, "token": self.token}
        if host:
            fields["host"] = host
        return self._ask("control", wire.encode("control", **fields), "control_ok")["message"]

    def _ask(self, key: str, payload: bytes, expect: str) -> dict[str, Any]:
        for reply in self.session.get(keys.of(self.farm, key), payload=payload, timeout=QUERY_TIMEOUT_S):
            if reply.ok is None:
                continue
            msg = wire.decode(reply.ok.payload.to_bytes(), (expect, "error"))
            if msg["type"] == "error":
                raise EvofarmError(msg["error"])
            return msg
        raise EvofarmError(f"no server answered on {keys.of(self.farm, key)}")

    def close(self) -> None:
        for entity in self._entities:
            try:
                entity.undeclare()
            except Exception:
                pass
        self._entities.clear()
        if self.session is not None:
            self.session.close()
            self.session = None

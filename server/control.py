"""Provides the farm server's control endpoint: pause, resume, drain, undrain, checkpoint and
stop, each with the run's control token. Part of `service.FarmService`."""

from __future__ import annotations

import secrets

import zenoh

from evofarm.common import wire
from evofarm.common.errors import ValidationError

from .service_log import log


class Control:
    """The operator's messages (the dashboard's keys, `evofarm control`)."""

    def _on_control(self, query: zenoh.Query, now: float) -> None:
        msg = wire.decode(self._payload(query), "control")
        action, host = msg["action"], msg.get("host", "")
        if action not in wire.CONTROL_ACTIONS:
            raise ValidationError(f"control.action: {action!r} is not one of {', '.join(wire.CONTROL_ACTIONS)}")
        if self.control_token is None or not secrets.compare_digest(msg["token"].encode(), self.control_token.encode()):
            self.scheduler.counters["refused_controls"] += 1
            if self._invalid_said.allow("refused control", now):
                log.warning("control %r refused: wrong control token", action)
            self._reply(query, "error", error="refused: wrong control token (see the run directory's control.token)")
            return
        if action in ("drain", "undrain") and not host:
            raise ValidationError(f"control.host: {action} needs the machine's host name")
        sched = self.scheduler
        if action in ("pause", "resume"):
            message = sched.pause(now, action == "pause")
        elif action in ("drain", "undrain"):
            message = sched.drain(host, now, action == "drain")
        elif action == "checkpoint":
            self._journal_told()
            message = self.checkpoint(now, wait=True) or f"checkpoint written at {sched.strategy.steps} {sched.strategy.unit}"
        else:
            self.stop_reason = "stopped on request"
            sched.event(now, "stop requested by a control message")
            self.stop_requested.set()
            message = "the server is stopping (checkpoint, then exit)"
        sched.counters["controls"] += 1
        self._reply(query, "control_ok", action=action, message=message)
        self._serve_waiting(now)

"""Provides the farm server's watch on its workers: their liveliness tokens (registration, and
a closed session's leases revoked at once) and the pings of lease holders, whose pongs keep
their leases. Part of `service.FarmService`."""

from __future__ import annotations

import zenoh

from evofarm.common import keys, wire

from .service_log import log


class Liveness:
    """Tokens and pings."""

    def _on_alive(self, sample: zenoh.Sample, now: float) -> None:
        worker = keys.last(sample.key_expr)
        if len(worker) > wire.MAX_NAME:  # no message could name it: a client's junk token
            self.scheduler.counters["invalid_tokens"] += 1
            return
        if sample.kind == zenoh.SampleKind.DELETE:
            self.scheduler.worker_gone(worker, now)
        else:
            self.scheduler.register(worker, now)
        self._serve_waiting(now)  # leases freed: held queries may have work

    def _on_pong(self, payload: bytes, now: float) -> None:
        msg = wire.decode(payload, "pong")
        self.scheduler.pong(msg["worker"], msg["host"], msg.get("task_id"), msg["frame"], now, msg["proof"])

    def _ping_all(self, now: float) -> None:
        """Pings every lease holder. The pongs wait in one channel per ping until `_read_pongs`
        (a callback handler would start a Python thread per ping: ~0.3 ms more CPU each, 8 %
        of a core with 500 workers, measured with zenoh-python 1.10)."""
        self._read_pongs(now)
        for worker, lease in self.scheduler.to_ping().items():
            try:
                self._pings.append(self.session.get(
                    keys.ping(self.farm, worker), zenoh.handlers.FifoChannel(2),
                    payload=wire.encode("ping", farm=self.farm, token=wire.ping_token(lease)),
                    timeout=self.settings.ping_interval_s,
                ))
            except Exception as err:
                log.debug("ping to %s failed: %s", worker, err)

    def _read_pongs(self, now: float) -> None:
        """Handles the pongs that have come; forgets the pings whose query has ended."""
        still = []
        for replies in self._pings:
            try:
                while (reply := replies.try_recv()) is not None:
                    if reply.ok is not None:  # an error reply (timeout) is just a missing pong
                        self._handle("pong", reply.ok.payload.to_bytes(), now)
            except zenoh.ZError:  # the channel is empty and its query over
                continue
            still.append(replies)
        self._pings = still

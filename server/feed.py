"""Provides the farm server's state feed for dashboards: one status message every
``feed_interval_s``, and none while nobody listens. Part of `service.FarmService`."""

from __future__ import annotations

from evofarm.common import wire

from .service_log import log


class Feed:
    """The state feed."""

    def _publish_state(self, now: float) -> None:
        """One feed message, if a dashboard listens (no listener, no cost)."""
        feed = self._feed
        if feed is None or not feed.matching_status.matching:
            return
        after = max(0, self.scheduler.event_count - self.settings.feed_events)
        try:
            feed.put(wire.encode("status", status=self.status(now, after)))
            self.scheduler.counters["feed_messages"] += 1
        except Exception as err:  # the session is closing
            log.debug("state feed put failed: %s", err)

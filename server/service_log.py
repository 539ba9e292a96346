"""Provides the farm server's logger (shared by the modules `service.FarmService` is made of)."""

import logging

log = logging.getLogger("evofarm.server")

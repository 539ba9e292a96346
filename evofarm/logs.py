"""Provides logging setup: one line per event on stderr (stdout is left to results)."""

import logging
import sys


def setup_logging(level: str = "INFO") -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        stream=sys.stderr,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
        datefmt="%H:%M:%S",
        force=True,
    )
    try:
        import zenoh

        zenoh.init_log_from_env_or("error")
    except Exception:  # logging must never stop a command
        pass

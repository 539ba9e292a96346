"""Provides logging setup: one line per event on stderr (stdout is left to results), or in a
file while a dashboard owns the terminal."""

import logging
import sys


def setup_logging(level: str = "INFO", file: str | None = None) -> None:
    target = {"filename": file} if file else {"stream": sys.stderr}
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        **target,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
        datefmt="%H:%M:%S",
        force=True,
    )
    try:
        import zenoh

        zenoh.init_log_from_env_or("error")
    except Exception:  # logging must never stop a command
        pass

"""One logging format for every agent: time, level, agent, message."""

from __future__ import annotations

import logging
import os


def setup_logging(verbosity: int = 0) -> None:
    """``verbosity`` 0 = INFO, ≥1 = DEBUG, <0 = WARNING; ORACLE_LOG overrides (e.g. DEBUG)."""
    level = os.environ.get("ORACLE_LOG") or ("DEBUG" if verbosity > 0 else "WARNING" if verbosity < 0 else "INFO")
    logging.basicConfig(
        level=level.upper(),
        format="%(asctime)s.%(msecs)03d %(levelname)-7s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )

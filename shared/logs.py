"""One logging format for every agent: time, level, agent, message."""

from __future__ import annotations

import logging
import os

# Libraries whose INFO lines say nothing about the cell ("No OpenGL_accelerate module loaded" at every
# camera start): they speak from WARNING up unless ORACLE_LOG asks for DEBUG.
QUIET_LIBRARIES = ("OpenGL",)


def setup_logging(verbosity: int = 0) -> None:
    """``verbosity`` 0 = INFO, ≥1 = DEBUG, <0 = WARNING; ORACLE_LOG overrides (e.g. DEBUG)."""
    level = os.environ.get("ORACLE_LOG") or ("DEBUG" if verbosity > 0 else "WARNING" if verbosity < 0 else "INFO")
    logging.basicConfig(
        level=level.upper(),
        format="%(asctime)s.%(msecs)03d %(levelname)-7s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    if logging.getLogger().getEffectiveLevel() > logging.DEBUG:
        for name in QUIET_LIBRARIES:
            logging.getLogger(name).setLevel(logging.WARNING)

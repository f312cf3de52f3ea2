"""``oracle-grasp router``: a Zenoh router run from Python (no zenohd needed).

Agents in client mode connect to it; it routes samples, queries and
liveliness between them. With access control configured it logs every
denied action and failed login (shared.router_audit).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from shared.cli_parser import CliParser
from shared.errors import ConfigError, Stopped
from shared.keys import DEFAULT_PREFIX
from shared.logs import setup_logging
from shared.router_audit import AccessAudit, ZenohLogPipe
from shared.session import AgentRuntime, ZenohSettings

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def build_parser() -> argparse.ArgumentParser:
    p = CliParser(
        prog="oracle-grasp router",
        description="Run a Zenoh router for the cell. Agents join with --mode client --connect tcp/HOST:7447.",
    )
    p.add_argument("--listen", "-l", action="append", default=[], metavar="ENDPOINT",
                   help=f"endpoint to listen on (repeatable; default {DEFAULT_LISTEN})")
    p.add_argument("--connect", "-e", action="append", default=[], metavar="ENDPOINT",
                   help="another router to connect to (repeatable)")
    p.add_argument("--config", dest="zenoh_config", metavar="FILE.json5", help="Zenoh config file (JSON5), e.g. deploy/router.json5")
    p.add_argument("--prefix", default=DEFAULT_PREFIX, help="key prefix of the cell (for the router's liveliness token)")
    p.add_argument("-v", "--verbose", action="count", default=0)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    listen = tuple(args.listen) or (() if args.zenoh_config else (DEFAULT_LISTEN,))
    audit = AccessAudit(logging.getLogger("oracle.router.access"), verbatim="RUST_LOG" in os.environ)
    try:
        settings = ZenohSettings(mode="router", listen=listen, connect=tuple(args.connect),
                                 config_file=args.zenoh_config, prefix=args.prefix)
        with ZenohLogPipe(audit), AgentRuntime(role="router", settings=settings) as rt:
            rt.log.info("router listening on %s", ", ".join(listen) or "(from config)")
            print(f"router ready: {' '.join(listen)}", flush=True)
            rt.wait()
    except Stopped:
        return 0
    except ConfigError as exc:
        print(f"oracle-grasp router: error: {exc}", file=sys.stderr, flush=True)
        return 2
    return 0

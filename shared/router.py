"""``oracle-grasp router``: a Zenoh router run from Python (no zenohd needed).

Agents in client mode connect to it; it routes samples, queries and
liveliness between them. With access control configured it logs every
denied action and failed login (shared.router_audit).
"""

from __future__ import annotations

import argparse
import contextlib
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
    p.add_argument("--no-access-log", dest="access_log", action="store_false",
                   help="do not log denied actions and failed logins (with access control on, Zenoh then writes "
                        "no line per decision: more messages per second through the router, see deploy/README.md)")
    p.add_argument("-v", "--verbose", action="count", default=0)
    return p


def access_log(enabled: bool) -> contextlib.AbstractContextManager:
    """Zenoh's access decisions and refused logins as the router's log lines (shared.router_audit)."""
    if not enabled:
        return contextlib.nullcontext()
    return ZenohLogPipe(AccessAudit(logging.getLogger("oracle.router.access"), verbatim="RUST_LOG" in os.environ))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    listen = tuple(args.listen) or (() if args.zenoh_config else (DEFAULT_LISTEN,))
    try:
        settings = ZenohSettings(mode="router", listen=listen, connect=tuple(args.connect),
                                 config_file=args.zenoh_config, prefix=args.prefix)
        with access_log(args.access_log), AgentRuntime(role="router", settings=settings) as rt:
            rt.log.info("router listening on %s", ", ".join(listen) or "(from config)")
            print(f"router ready: {' '.join(listen)}", flush=True)
            rt.wait()
    except Stopped:
        return 0
    except ConfigError as exc:
        print(f"oracle-grasp router: error: {exc}", file=sys.stderr, flush=True)
        return 2
    return 0

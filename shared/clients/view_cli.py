"""``oracle-grasp view``: flags, the bus session, and the line that says where to point Foxglove.

Exit codes: 0 stopped (Ctrl-C, SIGTERM, ``--duration``), 1 the view failed,
2 bad input (a flag, a key expression, a port in use).
"""

from __future__ import annotations

import argparse
import socket
import sys

from shared.cli_parser import CliParser
from shared.errors import ConfigError, OracleGraspError
from shared.logs import setup_logging


def build_parser() -> argparse.ArgumentParser:
    from shared.clients.view import DEFAULT_PORT
    from shared.session import add_zenoh_arguments

    p = CliParser(
        prog="oracle-grasp view",
        description="Serve the cell live to Foxglove over its WebSocket protocol: camera images and depth, the "
                    "reasoner's overlay, the grasp as image annotations and as a 3-D pose, joint states, the "
                    "transforms of arm, cameras and grasp (/tf), the planned trajectory (plot data), pick results "
                    "and commands as log lines (/log), and with --scene the simulated world in 3-D. In Foxglove: "
                    "Open connection → Foxglove WebSocket → ws://HOST:PORT. A slow or vanished viewer never "
                    "slows the cell.")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default: 127.0.0.1, this machine only; 0.0.0.0 for other machines)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"WebSocket port (default: {DEFAULT_PORT})")
    p.add_argument("--keys", nargs="+", default=[], metavar="KEYEXPR",
                   help="which streams to show, as key expressions (default: PREFIX/**, everything), "
                        "e.g. 'oracle/camera/overhead/**' 'oracle/grasp/**'")
    p.add_argument("--exclude", nargs="+", default=[], metavar="KEYEXPR", help="key expressions to leave out")
    p.add_argument("--no-depth", dest="depth", action="store_false", help="leave the depth images out")
    p.add_argument("--max-image-rate", type=float, default=15.0, metavar="HZ",
                   help="at most HZ images per second per camera and overlay (default: 15; 0 = every frame)")
    p.add_argument("--backlog", type=int, default=64, metavar="N",
                   help="messages queued per viewer before its oldest are dropped (default: 64)")
    p.add_argument("--scene", action="store_true",
                   help="also draw the simulated world (table, arm, object) as 3-D primitives on /scene")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    add_zenoh_arguments(p)
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-v: debug)")
    p.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(-1 if args.quiet else args.verbose)
    try:
        return _serve(args)
    except OracleGraspError as exc:
        print(f"oracle-grasp view: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ConfigError) else 1


def _serve(args: argparse.Namespace) -> int:
    from shared.clients.view import View, ViewConfig
    from shared.session import AgentRuntime, settings_from_args

    if args.duration is not None and args.duration <= 0:
        raise ConfigError(f"--duration {args.duration}: expected > 0 s")
    config = ViewConfig(host=args.host, port=args.port, keys=tuple(args.keys), exclude=tuple(args.exclude),
                        depth=args.depth, max_image_rate_hz=args.max_image_rate, backlog=args.backlog,
                        scene=args.scene)
    settings = settings_from_args(args)
    with AgentRuntime(role="viewer", settings=settings) as rt:
        with View(rt.session, config=config, keys=rt.keys) as view:
            host = socket.gethostname() if config.host in ("0.0.0.0", "::") else config.host
            print(f"view ready: in Foxglove, Open connection → Foxglove WebSocket → ws://{host}:{view.port}",
                  flush=True)
            rt.wait(args.duration)
    return 0


if __name__ == "__main__":
    sys.exit(main())

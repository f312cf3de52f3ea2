"""``oracle-grasp pool status``: which reasoners are in the pool, what each has in flight and has served.

Members are the liveliness tokens ``{prefix}/pool/member/*``; each answers
``{prefix}/pool/status/{id}`` with a ``ReasonerStatus``. A member that is up
but does not answer in time is listed as such. Exit 0 when at least one
reasoner is up, 1 when none is, 2 on bad flags or no bus.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from dataclasses import asdict

from shared import codec
from shared.cli_parser import CliParser
from shared.errors import OracleGraspError
from shared.keys import Keys
from shared.pool_messages import ReasonerStatus
from shared.session import add_zenoh_arguments, open_session, settings_from_args

PROG = "oracle-grasp pool"


def build_parser() -> argparse.ArgumentParser:
    p = CliParser(prog=PROG, description="The pool of reasoners on the bus.",
                  epilog="example: oracle-grasp pool status --mode client --connect tcp/ROUTER:7447")
    p.add_argument("action", choices=["status"], help="status: each reasoner, its capacity, in flight, served")
    p.add_argument("--timeout", type=float, default=3.0, metavar="S", help="seconds to wait for answers (default 3)")
    p.add_argument("--json", action="store_true", help="one JSON object per reasoner, one per line")
    add_zenoh_arguments(p)
    return p


def pool_status(session, keys, *, timeout_s: float) -> tuple[list[str], dict[str, ReasonerStatus]]:
    """(members up, sorted; their statuses by id) as the bus answers them now."""
    members = sorted(str(r.ok.key_expr).rsplit("/", 1)[-1]
                     for r in session.liveliness().get(keys.pool_member("*"), timeout=timeout_s) if r.ok is not None)
    statuses = {}
    for reply in session.get(keys.pool_status("*"), timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            status = codec.decode(reply.ok.payload.to_bytes(), ReasonerStatus)
        except OracleGraspError:  # a malformed answer is shown as no answer
            continue
        statuses[status.reasoner] = status
    return members, statuses


def format_table(members: list[str], statuses: dict[str, ReasonerStatus]) -> str:
    rows = [("reasoner", "capacity", "in flight", "queued", "served", "won/bids", "cameras", "oracle")]
    for ident in members:
        s = statuses.get(ident)
        if s is None:
            rows.append((ident, "?", "(up, no status answer)", "", "", "", "", ""))
            continue
        flight = f"{len(s.in_flight)}" + (f" ({', '.join(s.in_flight)})" if s.in_flight else "")
        rows.append((ident, str(s.capacity), flight, str(s.queued), str(s.served), f"{s.won}/{s.bids}",
                     ",".join(s.cameras) or "all", f"{s.oracle}/{s.model}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    total = sum(s.capacity for i, s in statuses.items() if i in members)
    busy = sum(len(s.in_flight) for i, s in statuses.items() if i in members)
    return "\n".join(lines + [f"{len(members)} reasoners up; {busy} of {total} slots in flight"])


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        settings = settings_from_args(args)
        session = open_session(settings, stop=threading.Event())
    except OracleGraspError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    with session:
        members, statuses = pool_status(session, Keys(settings.prefix), timeout_s=args.timeout)
    if args.json:
        for ident in members:
            s = statuses.get(ident)
            print(json.dumps({"reasoner": ident, "status": asdict(s) if s else None}, default=str))
    else:
        print(format_table(members, statuses) if members else "no reasoner in the pool")
    return 0 if members else 1

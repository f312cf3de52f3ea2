"""``oracle-grasp rereason``: the reasoner's side of re-reasoning from recordings.

The application (reading recordings, comparing grasps, writing the results)
is a client like the demo and the eval: :mod:`shared.cell.rereason`. It
needs the method in process, and ``shared`` imports no agent, so the CLI
dispatches this command here, by name: this module is the one boundary
where a client runs an agent's method. It builds the oracle and the method
from the reasoner's own flags and hands the application an
:class:`InProcessReasoner`.
"""

from __future__ import annotations

import argparse
import logging
import sys

from reasoner_agent.oracle_flags import (
    KEY_HELP, add_method_argument, add_oracle_arguments, add_schedule_arguments, oracle_options,
    refinements_from,
)
from shared.cli_parser import CliParser
from shared.errors import OracleGraspError

PROG = "oracle-grasp rereason"
EPILOG = """\
examples:
  oracle-grasp rereason out/demo-*/cell.mcap --oracle annotation          # the method's ceiling on the same frames
  oracle-grasp rereason cell.mcap --oracle openai --base-url http://gpu:8000/v1 --model NAME --prompts mine.json
  oracle-grasp rereason cam_000.mcap cam_001.mcap --fail-over 20           # CI gate: exit 1 when a grasp moves > 20 mm

For every recorded request the method runs on the frame the recorded grasp names, with the request's own
options and the method the recorded grasp names (--method paper|refined [--without ...] sets another); the table sets recorded against new: refined pixel p*, angle, depth, status, the distance between the
two grasps (px, and mm between their points), queries and time. Simulated recordings hold the scene, so both are
also scored against its annotations. Writes OUT/rereason.json, OUT/rereason.md and OUT/sheet.png (recorded |
new overlays of the requests that moved most). Exit 0 done, 1 --fail-over tripped (a grasp moved more than MM
or was lost), 2 bad input, 3 the oracle answered no request.
""" + KEY_HELP


def build_parser() -> argparse.ArgumentParser:
    from shared.cell.rereason.run import add_arguments

    p = CliParser(prog=PROG, description="Run the method again on recorded frames and compare the grasps.",
                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    add_oracle_arguments(p)
    m = p.add_argument_group("method")
    add_method_argument(m, without=True, as_recorded=True)
    add_schedule_arguments(m)
    p.add_argument("-v", "--verbose", action="store_true", help="log what the oracle does (retries, replies)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # Oracle retries log warnings; without -v only the results and error lines show.
    logging.basicConfig(level=logging.INFO if args.verbose else logging.ERROR, format="%(name)s: %(message)s")
    from reasoner_agent.in_process import InProcessReasoner
    from shared.cell.demo import default_out
    from shared.cell.rereason.run import config_from_args, rereason

    try:
        config = config_from_args(args, default_out=default_out("rereason"))
        with InProcessReasoner.from_args(args, options=oracle_options(args),
                                         refinements=refinements_from(args)) as reasoner:
            return rereason(config, reasoner)
    except OracleGraspError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

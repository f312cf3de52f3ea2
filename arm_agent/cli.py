"""``oracle-grasp arm`` / ``python -m arm_agent``: the simulated Franka cell on the bus."""

from __future__ import annotations

import argparse
import sys

from arm_agent.agent import ArmAgent, ArmConfig
from arm_agent.cell import CellConfig
from arm_agent.objects import object_names
from arm_agent.world import robot_mjcf_path
from shared.errors import ConfigError
from shared.logs import setup_logging
from shared.session import AgentRuntime, add_zenoh_arguments, settings_from_args


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="oracle-grasp arm",
        description="Own the simulated cell (Franka Panda, table, one object), publish its state, and pick "
                    "objects: on a 'pick' command the arm asks the reasoner for a grasp, checks it, plans it "
                    "with IK and Ruckig, runs it and reports a PickResult.",
    )
    add_zenoh_arguments(parser)
    g = parser.add_argument_group("cell")
    g.add_argument("--world", default="cell", help="world name in the keys sim/{world}/... (default: cell)")
    g.add_argument("--arm", default="panda", help="arm name in the keys arm/{arm}/... (default: panda)")
    g.add_argument("--realtime", type=float, default=1.0, metavar="FACTOR",
                   help="sim pace: 1 = real time (default), 2 = twice as fast, 0 = as fast as the CPU allows")
    g.add_argument("--speed", type=float, default=0.5, metavar="FRACTION",
                   help="speed factor s in (0, 1] on Franka's limits: velocity x s, acceleration x s^2, "
                        "jerk x s^3, so every plan is the same path in more or less time (default: 0.5)")
    g.add_argument("--robot-mjcf", type=_mjcf, default=None, metavar="FILE.xml",
                   help="a Panda MJCF (e.g. with meshes) with joints joint1..7, finger_joint1/2 and a 'hand' "
                        "body, in place of the bundled model")
    g.add_argument("--seed", type=int, default=0, help="seed of the first scene (default: 0); resets take the next")
    g.add_argument("--object", default="", metavar="NAME",
                   help=f"the first scene's object (default: drawn from the seed); one of: {', '.join(object_names())}")
    g.add_argument("--camera-prefix", default="", metavar="PREFIX",
                   help="the scene's cameras are PREFIX+NAME on the bus, e.g. cell2- (several cells on one bus)")
    g.add_argument("--grasp-timeout-s", type=float, default=60.0, metavar="S",
                   help="how long a pick waits for a grasp before it ends with 'timeout' (default: 60)")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log lines (-v: debug)")
    return parser


def _mjcf(value: str) -> str:
    try:
        return robot_mjcf_path(value)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def config_from_args(args: argparse.Namespace) -> ArmConfig:
    if args.object and args.object not in object_names():
        raise ConfigError(f"--object {args.object!r}: expected one of {', '.join(object_names())}")
    cell = CellConfig(seed=args.seed, object_name=args.object, realtime=args.realtime, speed=args.speed,
                      robot_mjcf=args.robot_mjcf)
    return ArmConfig(world=args.world, arm=args.arm, cell=cell, grasp_timeout_s=args.grasp_timeout_s,
                     camera_prefix=args.camera_prefix)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    try:
        settings = settings_from_args(args)
        config = config_from_args(args)
        with AgentRuntime(role="arm", ident=config.arm, settings=settings) as rt:
            ArmAgent(rt, config).run()
    except ConfigError as exc:
        print(f"oracle-grasp arm: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

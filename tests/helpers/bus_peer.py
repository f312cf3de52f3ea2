"""A minimal agent process for bus tests: echoes ArmCommands as PickResults,
answers grasp queries, reports its malformed count. Prints "ready" once up."""

from __future__ import annotations

import argparse
import sys

from shared import codec
from shared.messages import ArmCommand, FrameRef, Grasp, Header, Intrinsics, PickResult, Pose
from shared.session import AgentRuntime, add_zenoh_arguments, settings_from_args


def main() -> int:
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    parser.add_argument("--ident", default="peer")
    args = parser.parse_args()
    with AgentRuntime(role="testpeer", ident=args.ident, settings=settings_from_args(args)) as rt:
        def on_command(key: str, cmd: ArmCommand) -> None:
            rt.put(rt.keys.arm_result("test"), PickResult(header=Header.now(), arm="test", request_id=cmd.request_id,
                                                          status="refused", reason=f"malformed so far: {rt.malformed.total()}"))

        rt.subscribe(rt.keys.arm_command("test"), ArmCommand, on_command)
        grasp = Grasp(header=Header.now(seq=7), request_id="q", frame=FrameRef(
            camera="test", header=Header(), intrinsics=Intrinsics(fx=1, fy=1, cx=0, cy=0), T_world_camera=Pose(),
            width=640, height=480), pixel=(320.0, 240.0), oracle="test")

        def on_query(query) -> None:
            query.reply(rt.keys.grasp("test"), codec.encode(grasp), encoding=codec.zenoh_encoding(grasp))

        rt.declare(rt.session.declare_queryable(rt.keys.grasp_all(), on_query, complete=False))
        print("ready", flush=True)
        rt.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())

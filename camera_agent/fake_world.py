"""A stand-in world owner: serves a small scene and moves a box upward.

It answers ``{prefix}/sim/{world}/model`` with :data:`SCENE_XML` and puts a
``SimState`` at ``--rate`` Hz in which the box rises at ``--speed`` m/s from
rest on the table until it is ``--lift`` m up, then stays there. It lets the
camera be run, tested and benchmarked without the arm agent:

    python -m camera_agent.fake_world --world cell
    oracle-grasp camera --source mujoco --world cell --camera overhead

Geometry (metres, world frame, z up): table top at :data:`TABLE_TOP_Z`, a cube
of side ``2 * BOX_HALF`` centred at (BOX_X, BOX_Y), cameras ``overhead``
(:data:`OVERHEAD_Z` above the origin, looking down, image +y = world +y) and
``hand`` (tilted, off to the side).
"""

from __future__ import annotations

import sys
import time

import numpy as np
import zenoh

from shared import codec
from shared.cli_parser import CliParser
from shared.logs import setup_logging
from shared.messages import Header, SimModel, SimState
from shared.session import AgentRuntime, add_zenoh_arguments, settings_from_args

TABLE_TOP_Z = 0.40
BOX_HALF = 0.03
BOX_X, BOX_Y = 0.10, -0.05
OVERHEAD_Z = 1.20
OVERHEAD_FOVY_DEG = 50.0

SCENE_XML = f"""
<mujoco model="fake_world">
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0 2.5" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.35 0.35 0.4 1"/>
    <geom name="table" type="box" pos="0 0 {TABLE_TOP_Z / 2}" size="0.5 0.4 {TABLE_TOP_Z / 2}" rgba="0.6 0.45 0.3 1"/>
    <body name="box" pos="{BOX_X} {BOX_Y} {TABLE_TOP_Z + BOX_HALF}">
      <freejoint name="box"/>
      <geom type="box" size="{BOX_HALF} {BOX_HALF} {BOX_HALF}" rgba="0.85 0.1 0.1 1"/>
    </body>
    <camera name="overhead" pos="0 0 {OVERHEAD_Z}" xyaxes="1 0 0 0 1 0" fovy="{OVERHEAD_FOVY_DEG}"/>
    <camera name="hand" pos="0.6 -0.6 1.0" xyaxes="0.707 0.707 0 -0.4 0.4 0.825" fovy="58"/>
  </worldbody>
</mujoco>
"""


def box_bottom_z(t_s: float, *, speed_m_s: float, lift_m: float) -> float:
    """Height of the box's bottom face at sim time ``t_s``."""
    return TABLE_TOP_Z + min(max(t_s, 0.0) * speed_m_s, lift_m)


def box_qpos(t_s: float, *, speed_m_s: float, lift_m: float) -> np.ndarray:
    z = box_bottom_z(t_s, speed_m_s=speed_m_s, lift_m=lift_m) + BOX_HALF
    return np.array([BOX_X, BOX_Y, z, 1.0, 0.0, 0.0, 0.0])


def scene_model(world: str, model_id: str) -> SimModel:
    return SimModel(header=Header.now(stamp_ns=0), world=world, model_id=model_id, mjcf=SCENE_XML,
                    cameras=["overhead", "hand"], object_name="box", object_body="box")


def serve(rt: AgentRuntime, *, world: str, rate_hz: float, speed_m_s: float, lift_m: float,
          model_id: str = "fake-1") -> None:
    """Answer model queries and put states until ``rt.stop``."""
    model_bytes = codec.encode(scene_model(world, model_id))
    encoding = codec.zenoh_encoding(SimModel)

    def on_query(query: zenoh.Query) -> None:
        query.reply(rt.keys.sim_model(world), model_bytes, encoding=encoding)

    rt.declare(rt.session.declare_queryable(rt.keys.sim_model(world), on_query, complete=False))
    state_key = rt.keys.sim_state(world)
    start, seq = time.monotonic(), 0
    rt.log.info("fake world %s: putting %s at %.3g Hz (box rises %.3g m/s up to %.3g m)", world, state_key,
                rate_hz, speed_m_s, lift_m)
    while not rt.stop.wait(1.0 / rate_hz):
        t_s = time.monotonic() - start
        seq += 1
        rt.put(state_key, SimState(header=Header.now(seq=seq, stamp_ns=int(t_s * 1e9)), world=world,
                                   model_id=model_id, qpos=box_qpos(t_s, speed_m_s=speed_m_s, lift_m=lift_m)), drop=True)


def main(argv: list[str] | None = None) -> int:
    parser = CliParser(prog="python -m camera_agent.fake_world", description=__doc__.split("\n\n")[0])
    parser.add_argument("--world", default="cell", help="world name in the keys (default: cell)")
    parser.add_argument("--rate", type=float, default=30.0, help="SimState rate in Hz (default: 30)")
    parser.add_argument("--speed", type=float, default=0.1, help="box lift speed in m/s (default: 0.1)")
    parser.add_argument("--lift", type=float, default=0.2, help="how high the box goes, m (default: 0.2)")
    parser.add_argument("--model-id", default="fake-1", help="model_id of the served scene")
    add_zenoh_arguments(parser)
    args = parser.parse_args(argv)
    setup_logging()
    with AgentRuntime(role="world", ident=f"fake-{args.world}", settings=settings_from_args(args)) as rt:
        serve(rt, world=args.world, rate_hz=args.rate, speed_m_s=args.speed, lift_m=args.lift,
              model_id=args.model_id)
    return 0


if __name__ == "__main__":
    sys.exit(main())

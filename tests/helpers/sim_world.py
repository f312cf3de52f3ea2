"""A stand-in for the arm's world on the bus: the small box scene as a
``SimModel`` queryable and a ``SimState`` publisher, for camera tests."""

from __future__ import annotations


import numpy as np
import zenoh

from camera_agent import fake_world
from shared import codec
from shared.messages import Header, RgbdFrame, SimModel, SimState
from tests.helpers.inbox import Inbox

WORLD = "t"


class World:
    """The test's world owner: a model queryable and a state publisher on one session."""

    def __init__(self, session: zenoh.Session, keys) -> None:
        self.session, self.keys = session, keys
        self.model = SimModel(header=Header(), world=WORLD, model_id="short", mjcf=fake_world.SCENE_XML)
        self.queries = 0
        self._queryable = session.declare_queryable(keys.sim_model(WORLD), self._on_query, complete=False)

    def _on_query(self, query: zenoh.Query) -> None:
        self.queries += 1
        query.reply(self.keys.sim_model(WORLD), codec.encode(self.model), encoding=codec.zenoh_encoding(SimModel))

    def put_state(self, qpos: np.ndarray, *, stamp_ns: int) -> None:
        state = SimState(header=Header(seq=stamp_ns, stamp_ns=stamp_ns), world=WORLD, model_id=self.model.model_id,
                         qpos=qpos)
        self.session.put(self.keys.sim_state(WORLD), codec.encode(state), encoding=codec.zenoh_encoding(SimState))

    def close(self) -> None:
        self._queryable.undeclare()


def put_until_seen(world: World, frames: Inbox, qpos: np.ndarray, *, stamp_ns: int) -> RgbdFrame:
    """Put a state again and again, as a world does, until a frame of it arrives.

    The first puts may reach the bus before the camera's subscription does."""
    for _ in range(60):
        world.put_state(qpos, stamp_ns=stamp_ns)
        try:
            return frames.wait_for(lambda _k, f, _s: f.header.stamp_ns == stamp_ns, timeout_s=0.5)[1]
        except TimeoutError:
            continue
    raise AssertionError(f"no frame of the state stamped {stamp_ns} in 30 s")

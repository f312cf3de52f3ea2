"""An arm agent on the bus for tests, with a reasoner that answers its requests with ground truth rebuilt
from the bus alone (the model from ``sim/{world}/model``, the SimState after the request's ``not_before``)."""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import replace

import mujoco
import numpy as np

from arm_agent.agent import ArmAgent, ArmConfig
from arm_agent.trust import TrustConfig
from arm_agent.truth import annotated_grasp
from arm_agent.workcell import Workcell, WorkcellConfig
from arm_agent.world import annotation_to_world, load_world_mjcf
from shared import codec
from shared.keys import Keys
from shared.messages import ArmCommand, ArmState, Grasp, GraspRequest, Header, PickResult, Pose, SimModel, SimState, Trajectory
from shared.session import AgentRuntime
from tests.helpers.inbox import Inbox

KEYS = Keys()
ARM, WORLD, CAMERA = "panda", "cell", "overhead"


class BusReasoner:
    """Answers grasp requests with ground truth rebuilt from the bus alone."""

    def __init__(self, session) -> None:
        self.session = session
        self.requests = Inbox(session, KEYS.request(CAMERA), GraspRequest)
        self.states = Inbox(session, KEYS.sim_state(WORLD), SimState)

    def wait_ready(self) -> None:
        # The agent declares its queryable before it publishes any state, and the
        # router keeps its order: after one SimState the model query is answered.
        self.states.get(timeout_s=30.0)

    def model(self) -> tuple[SimModel, mujoco.MjModel]:
        replies = list(self.session.get(KEYS.sim_model(WORLD), timeout=10.0))
        msg = codec.decode(replies[0].ok.payload.to_bytes(), SimModel)
        return msg, load_world_mjcf(msg.mjcf, msg.assets)

    def grasp_for(self, request: GraspRequest, **changes) -> Grasp:
        info, model = self.model()
        _, state, _ = self.states.wait_for(
            lambda _k, s, _kind: s.header.stamp_ns >= request.not_before_ns and s.model_id == info.model_id)
        data = mujoco.MjData(model)
        data.qpos[:] = state.qpos
        data.time = state.header.stamp_ns / 1e9
        mujoco.mj_forward(model, data)
        body = model.body(info.object_body).id
        pose = Pose(p=tuple(data.xpos[body]), q_wxyz=tuple(data.xquat[body]))
        ann = annotation_to_world(info.annotations[0], pose)
        offset = changes.pop("offset_world", None)
        target_xy = changes.pop("target_xy", None)
        if target_xy is not None:  # move the grasp to a table spot of this x, y
            offset = np.array([target_xy[0] - ann.center[0], target_xy[1] - ann.center[1], 0.0])
        grasp = annotated_grasp(model, data, center_world=np.array(ann.center), axis_world=np.array(ann.axis),
                                camera=CAMERA, request_id=request.request_id, stamp_ns=state.header.stamp_ns,
                                offset_world=offset)
        self.last_target_xy = np.array(grasp.p_world[:2])
        return replace(grasp, **changes)

    def close(self) -> None:
        self.requests.close()
        self.states.close()


def make_agent(settings, *, prepare=None, **workcell_changes) -> tuple[AgentRuntime, ArmAgent]:
    """An agent on its own session; ``prepare(cell)`` may alter the cell before the agent starts."""
    timeout = workcell_changes.pop("grasp_timeout_s", 5.0)
    trust = workcell_changes.pop("trust", TrustConfig())
    workcell_config = WorkcellConfig(object_name="cardboard box", seed=3, realtime=0, **workcell_changes)
    workcell = Workcell(workcell_config)
    if prepare is not None:
        prepare(workcell)
    rt = AgentRuntime(role="arm", ident=ARM, settings=settings).__enter__()
    agent = ArmAgent(rt, ArmConfig(world=WORLD, arm=ARM, workcell=workcell_config, grasp_timeout_s=timeout, trust=trust),
                     workcell=workcell)
    agent.start()
    return rt, agent


@contextmanager
def agent_bus(settings, session, **changes):
    """(agent, reasoner, results, arm states, trajectories) around an agent made by :func:`make_agent`."""
    rt, agent = make_agent(settings, **changes)
    reasoner = BusReasoner(session)
    inboxes = [Inbox(session, KEYS.arm_result(ARM), PickResult), Inbox(session, KEYS.arm_state(ARM), ArmState),
               Inbox(session, KEYS.arm_trajectory(ARM), Trajectory)]
    try:
        reasoner.wait_ready()
        yield (agent, reasoner, *inboxes)
    finally:
        for inbox in (reasoner, *inboxes):
            inbox.close()
        agent.close()
        rt.__exit__(None, None, None)



def command(session, name: str, **fields) -> None:
    msg = ArmCommand(header=Header.now(), command=name, **fields)
    session.put(KEYS.arm_command(ARM), codec.encode(msg), encoding=codec.zenoh_encoding(msg))


def put_grasp(session, grasp: Grasp) -> None:
    session.put(KEYS.grasp(CAMERA), codec.encode(grasp), encoding=codec.zenoh_encoding(grasp))


def result_for(results: Inbox, request_id: str) -> PickResult:
    _, result, _ = results.wait_for(lambda _k, r, _kind: r.request_id == request_id, timeout_s=30.0)
    return result

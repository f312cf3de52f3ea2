"""Each message that once stopped an agent, or made it grow without bound, now holds.

- ``GraspRequest(camera="")`` killed the reasoner's worker silently;
- ``ArmCommand(pick, camera="")`` made the arm exit, and so did a grasp with a NaN or ±inf angle;
  ``angle_rad=1e308`` was executed;
- frames under ever new camera names grew a ring each; the recorder's queue had no bound;
- a failing command ended the arm with exit code 0.
"""

from __future__ import annotations

import threading

import msgpack
import numpy as np
import pytest

from reasoner_agent.frames import MAX_CAMERAS, FrameStore
from shared import codec
from shared.errors import SchemaError
from shared.messages import ArmCommand, Grasp, GraspRequest, Header, PickResult
from shared.recording.recorder import Recorder, RecorderConfig
from tests.helpers.fuzz import a_grasp, small_frame
from tests.helpers.inbox import Inbox
from tests.helpers.samples import all_messages
from tests.test_arm_agent import ARM, KEYS, agent_bus, bus, command, result_for  # noqa: F401 - bus is a fixture
from tests.test_reasoner_agent import deliver_frame, frame_msg, put, request_msg, running_agent
from reasoner_agent.oracles.scripted import ScriptedOracle


def body_of(msg, **changes) -> bytes:
    body = msgpack.unpackb(codec.encode(msg), raw=False)
    body.update(changes)
    return msgpack.packb(body, use_bin_type=True)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), 1e308, 2.0])
def test_grasp_angles_outside_the_half_turn_are_schema_errors(value) -> None:
    with pytest.raises(SchemaError, match="angle_rad"):
        codec.decode(body_of(a_grasp("r"), angle_rad=value), Grasp)


def test_every_float_field_refuses_non_finite_numbers() -> None:
    checked = 0
    for msg in all_messages():
        body = msgpack.unpackb(codec.encode(msg), raw=False)
        for name, value in body.items():
            if isinstance(value, float):
                for bad in (float("nan"), float("inf")):
                    with pytest.raises(SchemaError, match=name):
                        codec.decode(msgpack.packb({**body, name: bad}, use_bin_type=True), type(msg))
                checked += 1
    assert checked >= 8


@pytest.mark.parametrize("cls, field", [(GraspRequest, "camera"), (ArmCommand, "camera"), (Grasp, "frame.camera")])
def test_empty_names_are_schema_errors(cls, field) -> None:
    msg = {GraspRequest: request_msg("r"), ArmCommand: ArmCommand(header=Header(), command="pick"),
           Grasp: a_grasp("r")}[cls]
    body = msgpack.unpackb(codec.encode(msg), raw=False)
    if field == "frame.camera":
        body["frame"]["camera"] = ""
    else:
        body[field] = ""
    with pytest.raises(SchemaError, match=field.split(".")[-1]):
        codec.decode(msgpack.packb(body, use_bin_type=True), cls)


def test_the_reasoner_serves_on_after_a_request_with_no_camera(client_settings, client_session) -> None:
    grasps = Inbox(client_session, KEYS.grasp("overhead"), Grasp)
    with running_agent(client_settings, ScriptedOracle.aiming_at([(300.0, 200.0)])) as agent:
        deliver_frame(client_session, agent, frame_msg())
        client_session.put(KEYS.request("overhead"), body_of(request_msg("bad"), camera=""))
        put(client_session, KEYS.request("overhead"), request_msg("good"))
        _, grasp, _ = grasps.wait_for(lambda k, g, _: g.request_id == "good", timeout_s=20)
        assert all(w.is_alive() for w in agent._workers) and agent.rt.malformed.total() == 1
    assert grasp.status == "ok"


def test_the_arm_goes_on_after_hostile_commands_and_grasps(bus, client_session) -> None:
    agent, reasoner, results, _states, trajectories = bus
    client_session.put(KEYS.arm_command(ARM), body_of(ArmCommand(header=Header.now(), command="pick"), camera=""))
    command(client_session, "pick", request_id="h1", camera="overhead")
    _, request, _ = reasoner.requests.get(timeout_s=30)
    for angle in (float("nan"), float("inf"), 1e308):
        client_session.put(KEYS.grasp("overhead"), body_of(reasoner.grasp_for(request), angle_rad=angle))
    assert result_for(results, "h1").status == "timeout"  # none of them was taken for an answer
    assert agent._thread.is_alive() and agent.rt.malformed.total() >= 4
    with pytest.raises(Exception):
        trajectories.get(timeout_s=0.5)  # and none moved the arm


def test_a_command_that_fails_is_answered_and_the_arm_goes_on(bus, client_session, monkeypatch) -> None:
    agent, reasoner, results, _states, _traj = bus

    def broken(cmd, halted):
        raise np.linalg.LinAlgError("SVD did not converge")

    monkeypatch.setattr(agent.cycle, "pick", broken)
    command(client_session, "pick", request_id="boom", camera="overhead")
    result = result_for(results, "boom")
    assert result.status == "error" and "SVD did not converge" in result.reason
    monkeypatch.undo()
    command(client_session, "reset", object_name="mug", seed=2)
    command(client_session, "pick", request_id="after", camera="overhead")
    _, request, _ = reasoner.requests.get(timeout_s=30)
    client_session.put(KEYS.grasp("overhead"), codec.encode(reasoner.grasp_for(request)))
    assert result_for(results, "after").status in ("succeeded", "failed")
    assert agent.failed is None


def test_a_fatal_sim_error_is_kept_for_a_non_zero_exit(client_settings, client_session) -> None:
    with agent_bus(client_settings, client_session) as (agent, *_):
        def broken(_mode):
            raise RuntimeError("the sim broke")

        agent.idle_tick = broken
        assert agent.rt.stop.wait(10)
        assert isinstance(agent.failed, RuntimeError)


def test_frame_rings_are_bounded_in_number_too() -> None:
    store = FrameStore(ring=2)
    for i in range(300):
        store.put(small_frame(f"cam{i}"))
    stats = store.stats()
    assert len(stats.cameras) == MAX_CAMERAS and stats.held <= 2 * MAX_CAMERAS
    assert "cam299" in stats.cameras and "cam0" not in stats.cameras


class _StuckWriter:
    """A writer stuck on a full disk: write() blocks until released (the queue in front of it must stay bounded)."""

    class config:
        path = "stuck.mcap"

    def __init__(self) -> None:
        self.release = threading.Event()
        self.bytes_written = 0

    def write(self, *_a, **_k) -> None:
        self.release.wait(30)

    def flush_if_due(self) -> float:
        return 1.0


def test_the_recorder_queue_is_bounded(client_session) -> None:
    writer = _StuckWriter()
    config = RecorderConfig(keys=("fz/**",), queue_warn_bytes=1 << 20, max_queue_bytes=4 << 20, max_keys=8)
    with Recorder(client_session, writer, config=config) as rec:
        for i in range(200):
            client_session.put(f"fz/{i % 20}", bytes(100_000))
        deadline = threading.Event()
        while rec.stats.received < 200 and not deadline.wait(0.05):
            pass
        assert rec.stats.queued_bytes <= 4 << 20
        assert rec.stats.dropped_queue_full > 0 and rec.stats.dropped_new_key > 0
        writer.release.set()

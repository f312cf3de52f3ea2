"""Each message that once stopped an agent, or made it grow without bound, now holds.

- ``GraspRequest(camera="")`` killed the reasoner's worker silently;
- ``ArmCommand(pick, camera="")`` made the arm exit, and so did a grasp with a NaN or ±inf angle;
  ``angle_rad=1e308`` was executed;
- frames under ever new camera names grew a ring each; the recorder's queue had no bound;
- a failing command ended the arm with exit code 0.

The bus cases live with their agent's tests (test_arm_agent.py, test_reasoner_agent.py).
"""

from __future__ import annotations

import threading

import msgpack
import pytest

from reasoner_agent.rings import MAX_KEYS, FrameStore
from shared import codec
from shared.errors import SchemaError
from shared.messages import ArmCommand, Grasp, GraspRequest, Header
from shared.recording.recorder import Recorder, RecorderConfig
from tests.helpers.fuzz import a_grasp, body_of, small_frame
from tests.helpers.samples import all_messages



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
    assert checked >= 5  # every top-level float field of the sample messages


@pytest.mark.parametrize("cls, field", [(GraspRequest, "camera"), (ArmCommand, "camera"), (Grasp, "frame.camera")])
def test_empty_names_are_schema_errors(cls, field) -> None:
    msg = {GraspRequest: GraspRequest(header=Header(), request_id="r", camera="overhead"), ArmCommand: ArmCommand(header=Header(), command="pick"),
           Grasp: a_grasp("r")}[cls]
    body = msgpack.unpackb(codec.encode(msg), raw=False)
    if field == "frame.camera":
        body["frame"]["camera"] = ""
    else:
        body[field] = ""
    with pytest.raises(SchemaError, match=field.split(".")[-1]):
        codec.decode(msgpack.packb(body, use_bin_type=True), cls)


def test_frame_rings_are_bounded_in_number_too() -> None:
    store = FrameStore(ring=2)
    for i in range(300):
        store.put(small_frame(f"cam{i}"))
    stats = store.stats()
    assert len(stats.keys) == MAX_KEYS and stats.held <= 2 * MAX_KEYS
    assert "cam299" in stats.keys and "cam0" not in stats.keys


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

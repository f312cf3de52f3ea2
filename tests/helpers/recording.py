"""Publishing samples and recording them in tests: wait for the recorder's
subscription instead of sleeping, read recorded grasps back."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
import zenoh
from mcap.reader import make_reader

from shared import codec
from shared.messages import Grasp
from shared.recording.recorder import Recorder, RecorderConfig
from shared.recording.writer import RecordingWriter, WriterConfig

Sample = tuple[str, bytes, str]  # key, payload, Zenoh encoding
WAIT_S = 20.0


def wait_matched(publisher: zenoh.Publisher, timeout_s: float = WAIT_S) -> None:
    """Block until the publisher sees a subscriber (the recorder's), via a matching listener."""
    matched = threading.Event()
    listener = publisher.declare_matching_listener(lambda status: status.matching and matched.set())
    try:
        if not publisher.matching_status:
            assert matched.wait(timeout_s), f"no subscriber for {publisher.key_expr} in {timeout_s} s"
    finally:
        listener.undeclare()


def publish(session: zenoh.Session, samples: list[Sample]) -> None:
    """Put every sample, reliably, once each key has a subscriber."""
    publishers: dict[str, zenoh.Publisher] = {}
    try:
        for key, _, _ in samples:
            if key not in publishers:
                publishers[key] = session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
                wait_matched(publishers[key])
        for key, payload, encoding in samples:
            publishers[key].put(payload, encoding=encoding)
    finally:
        for pub in publishers.values():
            pub.undeclare()


def record_while(session: zenoh.Session, path: Path, expected: int, produce, **recorder_options) -> Recorder:
    """Record into ``path`` while ``produce()`` runs, until ``expected`` messages are written."""
    config = RecorderConfig(keys=recorder_options.pop("keys", ("oracle/**",)), **recorder_options)
    with RecordingWriter(WriterConfig(path=path)) as writer, Recorder(session, writer, config=config) as recorder:
        produce()
        assert recorder.wait_written(expected, timeout_s=WAIT_S), recorder.stats
    return recorder


def grasps(path: Path) -> list[Grasp]:
    """The grasps recorded in ``path``, in log-time order."""
    with open(path, "rb") as stream:
        return [codec.decode(m.data, Grasp) for _, ch, m in make_reader(stream).iter_messages(log_time_order=True)
                if ch.topic.startswith("oracle/grasp/")]


def what_was_decided(g: Grasp) -> tuple:
    """Everything of a grasp but its own header and timings."""
    picks = [(p.round, p.grid, p.cell, p.polygon, p.skipped) for p in g.picks]
    return (g.request_id, g.status, g.error, g.frame, g.pixel, g.refined_pixel, g.angle_rad, g.depth_m, g.p_camera,
            g.p_world, picks, g.scene_context, g.stopped_early, g.queries, g.oracle, g.model)


def protobuf_decoder(schema):
    """A decoder built from the file's own FileDescriptorSet: what any protobuf reader does."""
    pytest.importorskip("google.protobuf.descriptor_pb2")
    from tests.helpers.foxglove_client import protobuf_decoder as from_descriptor_set

    return from_descriptor_set(schema.name, schema.data)

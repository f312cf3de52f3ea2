"""The view's mailbox: Zenoh threads hand samples over without waiting; streams keep the newest, events queue."""

from __future__ import annotations

import threading

from shared import codec
from shared.clients.mailbox import Mailbox, is_stream
from tests.helpers.samples import all_messages

FRAME = codec.zenoh_encoding(next(m for m in all_messages() if m.SCHEMA == "oracle.RgbdFrame"))
GRASP = codec.zenoh_encoding(next(m for m in all_messages() if m.SCHEMA == "oracle.Grasp"))


def test_streams_keep_the_newest_sample_and_events_queue_in_arrival_order():
    box = Mailbox(event_depth=3)
    for i in range(5):
        box.put("oracle/camera/overhead/rgbd", FRAME, bytes([i]), i)
        box.put("oracle/grasp/overhead", GRASP, bytes([i]), i)
    box.put("oracle/viz/overhead/grasp", "image/jpeg", b"\xff\xd8", 9)
    taken = box.take(timeout_s=0)
    assert [(s.key.split("/")[1], s.payload) for s in taken] == [
        ("grasp", b"\x02"), ("grasp", b"\x03"), ("camera", b"\x04"), ("grasp", b"\x04"), ("viz", b"\xff\xd8")]
    assert box.superseded["oracle/camera/overhead/rgbd"] == 4 and box.overflowed["oracle/grasp/overhead"] == 2
    assert box.received["oracle/camera/overhead/rgbd"] == 5
    assert box.take(timeout_s=0) == []


def test_take_wakes_on_a_put_from_another_thread():
    box = Mailbox()
    putter = threading.Timer(0.05, lambda: box.put("oracle/arm/panda/state", "x", b"1", 1))
    putter.start()
    taken = box.take(timeout_s=10)
    putter.join()
    assert [s.payload for s in taken] == [b"1"]


def test_what_counts_as_a_stream():
    assert is_stream(FRAME)
    assert not is_stream(GRASP) and not is_stream("image/jpeg") and not is_stream("application/octet-stream")

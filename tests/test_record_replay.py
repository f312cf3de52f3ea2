"""Record → replay → record on a real router on loopback, with real files:
the second recording holds the same keys, encodings, payloads and order as
the first, malformed samples included, recorded as they came."""

from __future__ import annotations

import os
import threading
from pathlib import Path

from mcap.reader import make_reader

from shared import codec
from shared.keys import Keys
from shared.messages import ArmState, Header
from shared.recording import well_known as wk
from shared.recording.recorder import publish_time_ns
from shared.recording.replay import ReplayConfig, Replayer
from shared.session import open_session
from tests.helpers.recording import Sample, publish, record_while
from tests.helpers.samples import all_messages



def cell_samples() -> list[Sample]:
    """Every message type on its key, arm states in between, and samples a
    broken or foreign publisher might send."""
    keys = {"oracle.RgbdFrame": "oracle/camera/overhead/rgbd", "oracle.GraspRequest": "oracle/request/overhead",
            "oracle.Grasp": "oracle/grasp/overhead", "oracle.ArmState": "oracle/arm/panda/state",
            "oracle.Trajectory": "oracle/arm/panda/trajectory", "oracle.PickResult": "oracle/arm/panda/result",
            "oracle.ArmCommand": "oracle/arm/panda/command", "oracle.SimState": "oracle/sim/cell/state",
            "oracle.SimModel": "oracle/sim/cell/model", "oracle.PoolBid": Keys().pool_bid("overhead"),
            "oracle.GraspClaim": Keys().pool_claim("overhead"), "oracle.ReasonerStatus": Keys().pool_status("r")}
    samples: list[Sample] = []
    for i, msg in enumerate(all_messages()):
        samples.append((keys[msg.SCHEMA], codec.encode(msg), codec.zenoh_encoding(msg)))
        state = ArmState(header=Header.now(seq=i), arm="panda", q=(0.1 * i,) * 7)
        samples.append(("oracle/arm/panda/state", codec.encode(state), codec.zenoh_encoding(state)))
    samples += [
        ("oracle/viz/overhead/grasp", b"\xff\xd8\xff\xe0 not really a jpeg", "image/jpeg"),
        ("oracle/arm/panda/command", os.urandom(300), "application/msgpack;oracle.ArmCommand/1"),
        ("oracle/arm/panda/command", b"\x81\xa6header\x81\xa7wall_ns\xc3", "application/msgpack;oracle.ArmCommand/1"),
        ("oracle/camera/overhead/rgbd", b"", "zenoh/bytes"),
        ("oracle/arm/panda/state", codec.encode(state), codec.zenoh_encoding(state)),
    ]
    return samples


def read_back(path: Path) -> list[tuple[str, str, bytes, int, int]]:
    """(key, Zenoh encoding, payload, log time, publish time) in log-time order, via an indexed reader."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        assert reader.get_summary() is not None
        return [(wk.zenoh_key_of(ch), wk.zenoh_encoding_of(ch), m.data, m.log_time, m.publish_time)
                for _, ch, m in reader.iter_messages(log_time_order=True)]


def test_record_replay_record_is_identical(client_settings, tmp_path):
    samples = cell_samples()
    first, second = tmp_path / "first.mcap", tmp_path / "second.mcap"
    with open_session(client_settings) as recorder_session, open_session(client_settings) as other:
        recorder = record_while(recorder_session, first, len(samples), lambda: publish(other, samples))
        assert recorder.stats.received == len(samples) and recorder.error is None
        record_while(recorder_session, second, len(samples), lambda: Replayer(
            other, [first], config=ReplayConfig(rate=50.0), stop=threading.Event()).run())

    recorded = read_back(first)
    assert [(k, p, e) for k, e, p, _, _ in recorded] == samples  # malformed ones too, as they came
    replayed = read_back(second)
    assert [(k, e, p) for k, e, p, _, _ in replayed] == [(k, e, p) for k, e, p, _, _ in recorded]
    # Publish time is the header's wall time (kept through replay); receive time when there is none.
    for key, encoding, payload, log_time, publish_time in recorded:
        wall = publish_time_ns(payload)
        assert publish_time == (log_time if wall is None else wall), (key, encoding)
    assert [r[4] for r in replayed if publish_time_ns(r[2]) is not None] == \
           [r[4] for r in recorded if publish_time_ns(r[2]) is not None]


def test_channels_carry_key_encoding_and_schema(client_settings, tmp_path):
    samples = cell_samples()
    path = tmp_path / "channels.mcap"
    with open_session(client_settings) as recorder_session, open_session(client_settings) as other:
        record_while(recorder_session, path, len(samples) - 2, lambda: publish(other, samples),
                     exclude=("oracle/sim/**",))
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        recording = [m for m in reader.iter_metadata() if m.name == wk.RECORDING_METADATA]
    channels = {(ch.topic, ch.metadata[wk.META_ENCODING]): ch for ch in summary.channels.values()}
    assert not any(topic.startswith("oracle/sim/") for topic, _ in channels)
    grasp = channels[("oracle/grasp/overhead", "application/msgpack;oracle.Grasp/1")]
    assert grasp.message_encoding == "msgpack" and grasp.schema_id == 0
    assert grasp.metadata == {"zenoh_key": "oracle/grasp/overhead", "zenoh_encoding": "application/msgpack;oracle.Grasp/1",
                              "schema_name": "oracle.Grasp", "schema_version": "1"}
    jpeg = channels[("oracle/viz/overhead/grasp", "image/jpeg")]
    assert jpeg.message_encoding == "image/jpeg" and wk.META_SCHEMA not in jpeg.metadata
    assert len(recording) == 1 and recording[0].metadata["split_index"] == "0"
    counts = summary.statistics.channel_message_counts
    state = channels[("oracle/arm/panda/state", "application/msgpack;oracle.ArmState/1")]
    assert counts[state.id] == sum(1 for k, _, _ in samples if k == "oracle/arm/panda/state")


def test_overlapping_key_expressions_record_each_sample_once(client_settings, tmp_path):
    samples = [s for s in cell_samples() if s[0].startswith("oracle/arm/")]
    path = tmp_path / "overlap.mcap"
    with open_session(client_settings) as recorder_session, open_session(client_settings) as other:
        recorder = record_while(recorder_session, path, len(samples), lambda: publish(other, samples),
                                keys=("oracle/arm/**", "oracle/*/panda/state", "oracle/arm/panda/**"))
    assert recorder.stats.received == len(samples)
    assert [(k, p, e) for k, e, p, _, _ in read_back(path)] == samples

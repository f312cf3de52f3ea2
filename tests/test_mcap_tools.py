"""`oracle-grasp mcap info | recover | export` on real files, and the writer's
split and ``.active`` naming."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from shared import codec
from shared.images import encode_depth, encode_rgb
from shared.messages import ArmCommand, ArmState, Header, Pose, SimState, replace
from shared.recording.cli import mcap_main
from shared.recording.writer import RecordingWriter, WriterConfig
from tests.helpers.recording import protobuf_decoder
from tests.helpers.samples import INTR, POSE, all_messages, rgbd_frame

S = 1_000_000_000
T0 = 1_765_000_000 * S


def write(writer: RecordingWriter, key: str, msg, t_ns: int) -> None:
    writer.write(key, codec.encode(msg), encoding=codec.zenoh_encoding(msg), log_time_ns=t_ns, publish_time_ns=t_ns)


def test_info_reports_duration_counts_rates_and_schemas(tmp_path, capsys):
    path = tmp_path / "info.mcap"
    with RecordingWriter(WriterConfig(path=path, metadata={"host": "cell-pc"})) as writer:
        for i in range(101):  # 10 s of arm state at 10 Hz
            state = ArmState(header=Header(seq=i), arm="panda", q=(0.0,) * 7)
            writer.write("oracle/arm/panda/state", codec.encode(state), encoding=codec.zenoh_encoding(state),
                         log_time_ns=T0 + i * S // 10, publish_time_ns=T0)
        for i in range(11):
            writer.write("oracle/viz/overhead/grasp", b"\xff\xd8", encoding="image/jpeg", log_time_ns=T0 + i * S,
                         publish_time_ns=T0)
    assert mcap_main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"messages:\s+112\b", out) and re.search(r"duration:\s+10\.000 s", out)
    assert re.search(r"oracle/arm/panda/state\s+101 msgs \(\s*10\.10 Hz\)\s+: oracle\.ArmState/1 \[msgpack\]", out)
    assert re.search(r"oracle/viz/overhead/grasp\s+11 msgs \(\s*1\.10 Hz\)\s+: image/jpeg \[image/jpeg\]", out)
    assert "oracle-grasp.recording: host=cell-pc" in out
    # mcap info's lines: chunks of all, sizes (space saved), rate; attachment and metadata counts.
    assert re.search(r"\tzstd: \[(\d+)/\1 chunks\] \[[\d.]+ KiB/[\d.]+ KiB \([\d.]+%\)\] \[[\d.]+ B/sec\]", out), out
    assert re.search(r"^attachments: 0$", out, re.M) and re.search(r"^metadata:\s+1$", out, re.M)
    assert re.search(r"^start:\s+\S+ \(1765000000\.000000000\)$", out, re.M)  # exact ns, not float-rounded


def test_recover_cli_on_a_truncated_file(tmp_path, capsys):
    path = tmp_path / "cut.mcap"
    writer = RecordingWriter(WriterConfig(path=path, compression="lz4"))
    for i in range(30):
        write(writer, "oracle/arm/panda/state", ArmState(header=Header(seq=i), arm="panda", q=(0.0,) * 7), T0 + i)
        if i in (9, 19):
            writer.flush_now()
    writer.flush_now()
    active = Path(f"{path}.active")
    data = active.read_bytes()
    writer.close()
    active.write_bytes(data[: len(data) - 7])  # the last chunk's message index is cut

    assert mcap_main(["info", str(active)]) == 0
    assert "NOT INDEXED" in capsys.readouterr().out
    out_path = tmp_path / "recovered.mcap"
    assert mcap_main(["recover", str(active), "-o", str(out_path)]) == 0
    assert "30 messages" in capsys.readouterr().out
    with open(out_path, "rb") as stream:
        reader = make_reader(stream)
        assert reader.get_summary().statistics.message_count == 30
        seqs = [codec.decode(m.data, ArmState).header.seq for _, _, m in reader.iter_messages()]
    assert seqs == list(range(30))
    # A chunk cut in its middle is dropped whole; the ones before it survive.
    active.write_bytes(data[: len(data) // 2])
    assert mcap_main(["recover", str(active), "-o", str(tmp_path / "half.mcap")]) == 0
    assert re.search(r": (10|20) messages", capsys.readouterr().out)
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    assert mcap_main(["recover", str(tmp_path / "junk.mcap")]) == 1
    assert "not an MCAP file" in capsys.readouterr().err


def test_split_by_duration_names_files_in_order(tmp_path):
    config = WriterConfig(path=tmp_path / "run.mcap", split_duration_s=1.0)
    with RecordingWriter(config) as writer:
        for i in range(25):
            write(writer, "oracle/arm/panda/state", ArmState(header=Header(seq=i), arm="panda", q=(0.0,) * 7),
                  T0 + i * S // 10)
    assert [p.name for p in writer.paths] == ["run_000.mcap", "run_001.mcap", "run_002.mcap"]
    counts = []
    for path in writer.paths:
        with open(path, "rb") as stream:
            counts.append(make_reader(stream).get_summary().statistics.message_count)
    assert counts == [10, 10, 5] and not list(tmp_path.glob("*.active"))


def test_writer_refuses_to_overwrite(tmp_path):
    (tmp_path / "taken.mcap").write_bytes(b"x")
    with pytest.raises(Exception, match="exists"):
        RecordingWriter(WriterConfig(path=tmp_path / "taken.mcap"))


# --------------------------------------------------------------------------- export


def test_export_writes_foxglove_schemas_that_decode(tmp_path, capsys):
    rgb = np.random.default_rng(1).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    depth = np.full((48, 64), 0.75, np.float32)
    jpeg_frame = replace(rgbd_frame(), camera="hand", header=Header(seq=1, stamp_ns=2 * S),
                         rgb=encode_rgb(rgb, "jpeg"), depth=encode_depth(depth, "png_depth_u16_mm"))
    grasp = next(m for m in all_messages() if m.SCHEMA == "oracle.Grasp")
    state = ArmState(header=Header(stamp_ns=3 * S), arm="panda", q=tuple(0.1 * i for i in range(7)),
                     dq=(0.5,) * 7, gripper_width_m=0.06, T_world_ee=Pose(p=(0.4, 0.1, 0.3)))
    plan = next(m for m in all_messages() if m.SCHEMA == "oracle.Trajectory")
    result = next(m for m in all_messages() if m.SCHEMA == "oracle.PickResult")
    source = tmp_path / "cell.mcap"
    with RecordingWriter(WriterConfig(path=source)) as writer:
        write(writer, "oracle/camera/overhead/rgbd", rgbd_frame(), T0)
        write(writer, "oracle/camera/hand/rgbd", jpeg_frame, T0 + 1)
        write(writer, "oracle/grasp/overhead", grasp, T0 + 2)
        write(writer, "oracle/arm/panda/state", state, T0 + 3)
        write(writer, "oracle/sim/cell/state", SimState(header=Header(), world="cell", model_id="m", qpos=np.zeros(3)), T0 + 4)
        write(writer, "oracle/arm/panda/trajectory", plan, T0 + 7)
        write(writer, "oracle/arm/panda/result", result, T0 + 8)
        write(writer, "oracle/arm/panda/command", ArmCommand(header=Header(), command="reset", seed=4), T0 + 9)
        writer.write("oracle/viz/overhead/grasp", cv2.imencode(".jpg", rgb)[1].tobytes(), encoding="image/jpeg",
                     log_time_ns=T0 + 5, publish_time_ns=T0 + 5)
        writer.write("oracle/grasp/overhead", b"\x00garbage", encoding="application/msgpack;oracle.Grasp/1",
                     log_time_ns=T0 + 6, publish_time_ns=T0 + 6)
    out = tmp_path / "foxglove.mcap"
    assert mcap_main(["export", str(source), "--foxglove", str(out)]) == 0
    assert "oracle.SimState (1)" in capsys.readouterr().out
    assert mcap_main(["info", str(out)]) == 0  # another writer's file: schemas named by their records
    listing = capsys.readouterr().out
    assert re.search(r"/oracle/arm/panda/state/joints\s+1 msgs .*: foxglove\.JointStates \[protobuf\]", listing)
    assert re.search(r"/tf\s+\d+ msgs .*: foxglove\.FrameTransforms \[protobuf\]", listing)

    decoded: dict[str, list] = {}
    with open(out, "rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.message_encoding == "json":  # plot data: JSON with a JSON Schema
                assert schema.encoding == "jsonschema" and json.loads(schema.data)["title"] == schema.name
                value = json.loads(message.data)
            else:
                assert schema.encoding == "protobuf" and schema.name.startswith("foxglove.")
                assert channel.message_encoding == "protobuf"
                value = protobuf_decoder(schema)(message.data)
            decoded.setdefault(channel.topic, []).append((schema.name, value, message.log_time))
    schemas = {topic: items[0][0] for topic, items in decoded.items()}
    assert schemas == {
        "/oracle/camera/overhead/rgbd/rgb": "foxglove.RawImage", "/oracle/camera/overhead/rgbd/depth": "foxglove.RawImage",
        "/oracle/camera/overhead/rgbd/calibration": "foxglove.CameraCalibration",
        "/oracle/camera/hand/rgbd/rgb": "foxglove.CompressedImage", "/oracle/camera/hand/rgbd/depth": "foxglove.RawImage",
        "/oracle/camera/hand/rgbd/calibration": "foxglove.CameraCalibration",
        "/tf": "foxglove.FrameTransforms", "/oracle/grasp/overhead/annotations": "foxglove.ImageAnnotations",
        "/oracle/arm/panda/state/joints": "foxglove.JointStates", "/oracle/viz/overhead/grasp": "foxglove.CompressedImage",
        "/oracle/grasp/overhead/pose": "foxglove.PoseInFrame", "/log": "foxglove.Log",
        "/oracle/arm/panda/trajectory/plan": "oracle.TrajectoryPlot",
    }
    frame = rgbd_frame()
    _, raw, log_time = decoded["/oracle/camera/overhead/rgbd/rgb"][0]
    assert (raw.width, raw.height, raw.encoding, raw.step, raw.data) == (64, 48, "rgb8", 192, frame.rgb.data)
    assert raw.frame_id == "overhead_optical" and log_time == T0
    _, hand_depth, _ = decoded["/oracle/camera/hand/rgbd/depth"][0]
    assert hand_depth.encoding == "32FC1"
    assert np.allclose(np.frombuffer(hand_depth.data, "<f4"), 0.75)
    _, calib, _ = decoded["/oracle/camera/overhead/rgbd/calibration"][0]
    assert list(calib.K) == pytest.approx([INTR.fx, 0, INTR.cx, 0, INTR.fy, INTR.cy, 0, 0, 1])
    _, ann, _ = decoded["/oracle/grasp/overhead/annotations"][0]
    assert len(decoded["/oracle/grasp/overhead/annotations"]) == 1  # the garbage one is left out
    assert (ann.circles[1].position.x, ann.circles[1].position.y) == grasp.refined_pixel
    assert [(p.x, p.y) for p in ann.points[0].points] == grasp.picks[0].polygon
    assert ann.timestamp.seconds * S + ann.timestamp.nanos == grasp.frame.header.stamp_ns
    _, joints, _ = decoded["/oracle/arm/panda/state/joints"][0]
    assert [j.name for j in joints.joints][:2] == ["panda_joint1", "panda_joint2"]
    assert [j.position for j in joints.joints] == pytest.approx([*state.q, 0.03, 0.03])
    transforms = {t.child_frame_id: t for _, msg, _ in decoded["/tf"] for t in msg.transforms}
    assert set(transforms) == {"overhead", "overhead_optical", "hand", "hand_optical", "grasp_hand", "panda_ee"}
    target = transforms["grasp_hand"]  # the grasp's own frame: at p_camera, x turned onto the image axis
    assert target.parent_frame_id == "hand_optical"
    assert (target.translation.x, target.translation.y, target.translation.z) == pytest.approx(grasp.p_camera)
    assert 2 * np.arctan2(target.rotation.z, target.rotation.w) == pytest.approx(grasp.angle_rad)
    _, pose, _ = decoded["/oracle/grasp/overhead/pose"][0]
    assert pose.frame_id == "hand_optical" and pose.pose.position.z == pytest.approx(grasp.p_camera[2])
    _, plot, _ = decoded["/oracle/arm/panda/trajectory/plan"][0]
    assert plot["t_s"] == pytest.approx(list(plan.t_s)) and plot["joint7"] == pytest.approx(list(plan.q[:, 6]))
    lines = [m.message for _, m, _ in decoded["/log"]]
    assert lines == ["pick succeeded: mug, lifted 10.0 cm [request r-1]", "command reset, object random, seed 4"]
    cam = transforms["overhead"]
    assert (cam.translation.x, cam.translation.y, cam.translation.z) == POSE.p
    assert (cam.rotation.w, cam.rotation.x, cam.rotation.y, cam.rotation.z) == POSE.q_wxyz
    assert transforms["panda_ee"].translation.x == pytest.approx(0.4)


def test_leftover_recovery_skips_a_file_a_live_recorder_holds(tmp_path):
    from shared.recording.recover import recover_leftovers

    live = RecordingWriter(WriterConfig(path=tmp_path / "live.mcap"))
    write(live, "oracle/arm/panda/state", ArmState(header=Header(), arm="panda", q=(0.0,) * 7), T0)
    live.flush_now()
    dead = tmp_path / "dead.mcap.active"
    dead.write_bytes((tmp_path / "live.mcap.active").read_bytes())  # what a killed recorder leaves
    results = recover_leftovers(tmp_path)
    assert [r.output.name for r in results] == ["dead.mcap"] and results[0].messages == 1
    assert (tmp_path / "live.mcap.active").exists() and not dead.exists()
    live.close()
    assert (tmp_path / "live.mcap").exists()


def summary_groups(path: Path) -> tuple[set[int], list]:
    """The opcodes of the records in the summary section, and its SummaryOffsets."""
    from mcap.records import Footer, SummaryOffset
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as stream:
        records = list(StreamReader(stream, skip_magic=False).records)
    footer = next(r for r in records if isinstance(r, Footer))
    opcodes, offsets, position = set(), [r for r in records if isinstance(r, SummaryOffset)], 0
    with open(path, "rb") as stream:
        stream.seek(footer.summary_start)
        tail = stream.read()
    while footer.summary_start and position < len(tail) - 8 - 8:  # records up to the footer and magic
        opcode, length = tail[position], int.from_bytes(tail[position + 1: position + 9], "little")
        opcodes.add(opcode)
        position += 9 + length
    return opcodes, offsets


def test_summary_offsets_point_only_at_groups_that_exist(tmp_path):
    """Independent checkers (e.g. pymcap-cli doctor) reject a SummaryOffset to
    an empty group, which mcap's Python writer writes for attachments."""
    path = tmp_path / "offsets.mcap"
    with RecordingWriter(WriterConfig(path=path)) as writer:
        write(writer, "oracle/arm/panda/state", ArmState(header=Header(), arm="panda", q=(0.0,) * 7), T0)
    recovered = tmp_path / "copy.mcap"
    mcap_main(["recover", str(path), "-o", str(recovered)])
    for file in (path, recovered):
        opcodes, offsets = summary_groups(file)
        assert opcodes, f"{file}: no summary section"
        assert all(o.group_opcode in opcodes and o.group_length > 0 for o in offsets), (file, offsets)


def test_record_refuses_an_existing_output_before_joining_the_bus(tmp_path, capsys):
    from shared.recording.cli import record_main

    (tmp_path / "taken.mcap").write_bytes(b"x")
    # No router listens there: only a check made before connecting can answer.
    assert record_main(["-o", str(tmp_path / "taken.mcap"), "--mode", "client", "--connect", "tcp/127.0.0.1:9"]) == 1
    assert "taken.mcap exists" in capsys.readouterr().err


def test_export_reads_a_split_recording_as_one(tmp_path, capsys):
    grasp = next(m for m in all_messages() if m.SCHEMA == "oracle.Grasp")
    samples = [("oracle/camera/overhead/rgbd", rgbd_frame()), ("oracle/grasp/overhead", grasp),
               ("oracle/arm/panda/state", ArmState(header=Header(), arm="panda", q=(0.0,) * 7))] * 3
    whole, split = tmp_path / "whole.mcap", tmp_path / "split.mcap"
    for config in (WriterConfig(path=whole), WriterConfig(path=split, split_duration_s=1.0)):
        with RecordingWriter(config) as writer:
            for i, (key, msg) in enumerate(samples):
                write(writer, key, msg, T0 + i * S // 2)
    parts = sorted(tmp_path.glob("split_*.mcap"))
    assert len(parts) == 5
    outputs = []
    for name, args in (("whole", [str(whole)]), ("parts", list(map(str, parts))), ("named", [str(split)])):
        outputs.append(tmp_path / f"{name}-foxglove.mcap")
        assert mcap_main(["export", *args, "--foxglove", str(outputs[-1])]) == 0
    listing = capsys.readouterr().out
    exported = []
    for out in outputs:
        with open(out, "rb") as stream:
            reader = make_reader(stream)
            exported.append([(ch.topic, m.log_time) for _, ch, m in reader.iter_messages(log_time_order=True)])
    assert exported[0] == exported[1] == exported[2] and len(exported[0]) > len(samples)
    assert "/oracle/grasp/overhead/annotations" in listing
    assert mcap_main(["export", str(whole), str(parts[0]), "--foxglove", str(tmp_path / "two.mcap")]) == 2
    assert "one recording" in capsys.readouterr().err

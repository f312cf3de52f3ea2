"""The zenoh-cli decoder plugin, run as the real `zenoh` command."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from shared import codec
from shared.cli_codec import decode_to_json, encode_from_json
from shared.messages import ArmCommand, GraspRequest, Header, Image, Intrinsics, RgbdFrame, SimState
from shared.session import open_session
from tests.helpers.inbox import Inbox
from tests.helpers.processes import start_peer, zenoh_cli


def test_zenoh_get_prints_one_json_line_per_grasp(zenoh_router):
    peer = start_peer(zenoh_router.endpoint, "cli")
    try:
        out = subprocess.run(
            [zenoh_cli(), "--mode", "client", "--connect", zenoh_router.endpoint,
             "--cfg", "queries_default_timeout:20000", "get", "-s", "oracle/grasp/**", "--decoder", "msgpack"],
            capture_output=True, text=True, timeout=60,
        )
    finally:
        peer.kill()
        peer.wait()
    lines = [line for line in out.stdout.splitlines() if line.strip()]
    assert len(lines) == 1, out
    record = json.loads(lines[0])
    assert record["key"] == "oracle/grasp/test"
    assert record["value"]["schema"] == "oracle.Grasp"
    assert record["value"]["pixel"] == [320.0, 240.0]


def test_images_print_as_summaries_and_small_arrays_as_numbers():
    frame = RgbdFrame(header=Header(), camera="overhead", intrinsics=Intrinsics(fx=500, fy=500, cx=320, cy=240),
                      rgb=Image(encoding="rgb8", width=640, height=480, data=bytes(640 * 480 * 3)))
    line = decode_to_json("oracle/camera/overhead/rgbd", codec.encode(frame))
    assert len(line) < 1000
    assert json.loads(line)["value"]["rgb"] == "<image rgb8 640x480, 921600 bytes>"
    state = SimState(header=Header(), world="w", model_id="m", qpos=np.array([0.5, -1.0]))
    assert json.loads(decode_to_json("k", codec.encode(state)))["value"]["qpos"] == [0.5, -1.0]
    assert "error" in json.loads(decode_to_json("k", b"\xc1garbage"))


def test_overlays_print_as_image_summaries():
    # The reasoner's overlays on oracle/viz/** are plain JPEG, not msgpack.
    import cv2

    jpeg = cv2.imencode(".jpg", np.zeros((48, 64, 3), np.uint8))[1].tobytes()
    record = json.loads(decode_to_json("oracle/viz/overhead/grasp", jpeg))
    assert record["value"] == f"<image jpeg 64x48, {len(jpeg)} bytes>"
    assert "error" not in record


def test_encoder_turns_json_into_the_schema_of_the_key():
    cmd = codec.decode(encode_from_json("lab/arm/panda/command", '{"command": "reset", "object_name": "mug"}'))
    assert isinstance(cmd, ArmCommand) and cmd.object_name == "mug" and cmd.header.wall_ns > 0
    request = codec.decode(encode_from_json("x", '{"schema": "oracle.GraspRequest", "request_id": "r1", '
                                                 '"camera": "overhead"}'))
    assert isinstance(request, GraspRequest) and request.request_id == "r1"


@pytest.mark.parametrize("key, text, says", [
    ("oracle/arm/panda/command", '{"command": "jump"}', "'command'"),
    ("oracle/arm/panda/command", '{"command": "reset", "seed": "three"}', "'seed'"),
    ("oracle/arm/panda/command", "{command: home}", "JSON"),
    ("oracle/camera/overhead/rgbd", '{"command": "home"}', "schema"),
])
def test_encoder_refuses_a_bad_message_in_one_line(key, text, says):
    with pytest.raises(SystemExit) as exc:
        encode_from_json(key, text)
    assert says.lower() in str(exc.value).lower() and "\n" not in str(exc.value)


def test_zenoh_put_with_the_encoder_reaches_the_arm_key(zenoh_router, client_settings):
    with open_session(client_settings) as session:
        inbox = Inbox(session, "oracle/arm/panda/command", ArmCommand)
        put = [zenoh_cli(), "--mode", "client", "--connect", zenoh_router.endpoint, "put",
               "-k", "oracle/arm/panda/command", "--encoder", "msgpack"]
        ok = subprocess.run([*put, "-v", '{"command": "reset", "object_name": "mug", "seed": 3}'],
                            capture_output=True, text=True, timeout=60)
        assert ok.returncode == 0, ok.stderr
        _, cmd, _ = inbox.get(timeout_s=10)
        assert (cmd.command, cmd.object_name, cmd.seed) == ("reset", "mug", 3)
        bad = subprocess.run([*put, "-v", '{"command": "jump"}'], capture_output=True, text=True, timeout=60)
        assert bad.returncode == 1 and "Traceback" not in bad.stderr
        assert "field 'command'" in bad.stderr.strip().splitlines()[-1]
        inbox.close()

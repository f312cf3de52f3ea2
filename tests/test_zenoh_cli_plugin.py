"""The zenoh-cli decoder plugin, run as the real `zenoh` command."""

from __future__ import annotations

import json
import subprocess

import numpy as np

from shared import codec
from shared.cli_codec import decode_to_json
from shared.messages import Header, Image, Intrinsics, RgbdFrame, SimState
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

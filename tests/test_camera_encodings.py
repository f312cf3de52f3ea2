"""Every selectable encoding reaches a subscriber and decodes to the frame the
camera made: from the MuJoCo source, and from one file pair through the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import cv2
import numpy as np
import pytest

from camera_agent import fake_world
from camera_agent.agent import CameraConfig
from camera_agent.encoding import EncodingConfig
from camera_agent.render import RenderConfig
from camera_agent.sim_camera import SimCamera, SimCameraConfig
from shared.images import decode_depth_m, decode_rgb
from shared.keys import Keys
from shared.messages import RgbdFrame
from shared.session import AgentRuntime
from tests.helpers.inbox import Inbox
from tests.helpers.processes import REPO, agent_env
from tests.helpers.sim_world import WORLD, World, put_until_seen

W, H = 160, 120
# What each encoding may lose: JPEG a few grey levels, millimetre depth half a millimetre.
RGB_TOLERANCE = {"rgb8": 0, "png": 0, "jpeg": 8}
DEPTH_TOLERANCE_M = {"depth_f32_m": 0.0, "depth_u16_mm": 0.0005 + 1e-6, "png_depth_u16_mm": 0.0005 + 1e-6}


def _sim_frame(settings, session, encoding: EncodingConfig, *, stamp_ns: int) -> RgbdFrame:
    world = World(session, Keys())
    config = CameraConfig(camera="overhead", rate_hz=20.0, encoding=encoding)
    sim = SimCameraConfig(world=WORLD, render=RenderConfig(camera="overhead", width=W, height=H))
    try:
        with AgentRuntime(role="camera", ident="enc", settings=settings, handle_signals=False) as rt:
            frames = Inbox(session, rt.keys.camera_rgbd("overhead"), RgbdFrame)
            thread = threading.Thread(target=SimCamera(rt, config, sim).run)
            thread.start()
            try:
                return put_until_seen(world, frames, fake_world.box_qpos(0.0, speed_m_s=0.0, lift_m=0.0),
                                      stamp_ns=stamp_ns)
            finally:
                rt.stop.set()
                thread.join(10)
                frames.close()
    finally:
        world.close()


def test_mujoco_frames_in_every_encoding(client_settings, client_session):
    reference = _sim_frame(client_settings, client_session, EncodingConfig(), stamp_ns=1)
    rgb, depth = decode_rgb(reference.rgb), decode_depth_m(reference.depth)
    box_top = fake_world.OVERHEAD_Z - fake_world.TABLE_TOP_Z - 2 * fake_world.BOX_HALF
    assert depth[depth > 0].min() == pytest.approx(box_top, abs=0.002)
    for i, (rgb_enc, depth_enc) in enumerate([("jpeg", "png_depth_u16_mm"), ("png", "depth_u16_mm")]):
        frame = _sim_frame(client_settings, client_session, EncodingConfig(rgb=rgb_enc, depth=depth_enc),
                           stamp_ns=2 + i)
        assert (frame.rgb.encoding, frame.depth.encoding) == (rgb_enc, depth_enc)
        assert np.abs(decode_rgb(frame.rgb).astype(int) - rgb).mean() <= RGB_TOLERANCE[rgb_enc]
        np.testing.assert_allclose(decode_depth_m(frame.depth), depth, atol=DEPTH_TOLERANCE_M[depth_enc])


def test_cli_publishes_one_file_pair_as_jpeg_and_millimetres(tmp_path, zenoh_router, client_session):
    v, u = np.mgrid[0:H, 0:W]
    rgb = np.stack([u, v, 255 - u], axis=2).astype(np.uint8)  # smooth: fair to JPEG
    depth = (0.5 + 0.001 * u).astype(np.float32)
    cv2.imwrite(str(tmp_path / "one.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "other.png"), np.zeros((H, W, 3), np.uint8))  # in the folder, not asked for
    np.save(tmp_path / "one_depth.npy", depth)
    np.save(tmp_path / "other_depth.npy", depth)
    (tmp_path / "intrinsics.json").write_text(json.dumps({"fx": 100.0, "fy": 100.0, "cx": 79.5, "cy": 59.5}))
    inbox = Inbox(client_session, Keys().camera_rgbd("single"), RgbdFrame)
    proc = subprocess.run(
        [sys.executable, "-m", "camera_agent", "--source", "files", str(tmp_path / "one.png"), "--camera", "single",
         "--rgb-encoding", "jpeg", "--depth-encoding", "depth_u16_mm", "--mode", "client",
         "--connect", zenoh_router.endpoint],
        cwd=REPO, env=agent_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    _, frame, _ = inbox.get(timeout_s=10)
    assert "sent 1 frame" in proc.stderr
    inbox.close()
    assert (frame.rgb.encoding, frame.depth.encoding) == ("jpeg", "depth_u16_mm")
    assert np.abs(decode_rgb(frame.rgb).astype(int) - rgb).mean() <= RGB_TOLERANCE["jpeg"]
    np.testing.assert_allclose(decode_depth_m(frame.depth), depth, atol=DEPTH_TOLERANCE_M["depth_u16_mm"])

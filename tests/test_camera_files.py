"""The files source: every supported format round-trips onto the bus, and each
error names the file at fault."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from camera_agent.errors import SourceError
from camera_agent.files import load_frames, write_intrinsics, write_pair
from shared.images import decode_depth_m, decode_rgb
from shared.keys import Keys
from shared.messages import Intrinsics, Pose, RgbdFrame
from tests.helpers.inbox import Inbox
from tests.helpers.processes import REPO, agent_env

H, W = 30, 40
INTR = Intrinsics(fx=50.0, fy=51.0, cx=19.5, cy=14.5)
POSE = Pose(p=(0.1, 0.2, 1.0), q_wxyz=(0.0, 1.0, 0.0, 0.0))


def _images(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:H, 0:W]
    rgb = np.stack([u * 5 + 10 * seed, v * 6, 200 - u - v], axis=2).astype(np.uint8)  # smooth: fair to JPEG
    depth = rng.uniform(0.3, 2.0, (H, W)).astype(np.float32)
    depth[0, 0] = 0.0
    return rgb, depth


@pytest.mark.parametrize("colour_format, depth_format", [("png", "png"), ("png", "npy"), ("jpg", "png"),
                                                         ("jpeg", "npy")])
def test_every_format_round_trips(tmp_path, colour_format, depth_format):
    rgb, depth = _images()
    colour = write_pair(tmp_path, "a", rgb, depth, colour_format=colour_format, depth_format=depth_format)
    write_intrinsics(tmp_path / "intrinsics.json", INTR, POSE)
    for source in (tmp_path, colour):  # a folder, or one file of it
        [frame] = load_frames(source)
        assert frame.name == "a" and frame.intrinsics == INTR and frame.T_world_camera == POSE
        if colour_format == "png":
            np.testing.assert_array_equal(frame.rgb, rgb)
        else:
            assert np.abs(frame.rgb.astype(int) - rgb).mean() < 3  # lossy, same layout and channel order
        if depth_format == "npy":
            np.testing.assert_array_equal(frame.depth_m, depth)
        else:
            np.testing.assert_allclose(frame.depth_m, depth, atol=0.0005 + 1e-6)


def test_folder_pairs_by_name_and_own_intrinsics_win(tmp_path):
    for i, name in enumerate(("b", "a")):
        write_pair(tmp_path, name, *_images(i))
    write_intrinsics(tmp_path / "intrinsics.json", INTR)
    own = Intrinsics(fx=9.0, fy=9.0, cx=1.0, cy=1.0)
    write_intrinsics(tmp_path / "b_intrinsics.json", own)
    frames = load_frames(tmp_path)
    assert [f.name for f in frames] == ["a", "b"]
    assert frames[0].intrinsics == INTR and frames[1].intrinsics == own
    np.testing.assert_array_equal(frames[1].rgb, _images(0)[0])


def test_missing_depth_names_the_colour_file(tmp_path):
    rgb, _ = _images()
    cv2.imwrite(str(tmp_path / "lonely.png"), rgb)
    write_intrinsics(tmp_path / "intrinsics.json", INTR)
    with pytest.raises(SourceError, match=r"lonely\.png: no depth image; expected lonely_depth\.png"):
        load_frames(tmp_path)


def test_size_mismatch_names_both_files(tmp_path):
    rgb, depth = _images()
    write_pair(tmp_path, "a", rgb, depth[:, :-1])
    write_intrinsics(tmp_path / "intrinsics.json", INTR)
    with pytest.raises(SourceError, match=r"a_depth\.png: depth is 39x30 but a\.png is 40x30"):
        load_frames(tmp_path)


@pytest.mark.parametrize("broken", ["a.png", "a_depth.png", "a_depth.npy", "intrinsics.json"])
def test_unreadable_file_is_named(tmp_path, broken):
    rgb, depth = _images()
    write_pair(tmp_path, "a", rgb, depth, depth_format="npy" if broken.endswith(".npy") else "png")
    write_intrinsics(tmp_path / "intrinsics.json", INTR)
    (tmp_path / broken).write_bytes(b"\x00garbage\xff")
    with pytest.raises(SourceError, match=rf"{broken.replace('.', chr(92) + '.')}: unreadable"):
        load_frames(tmp_path)


def test_eight_bit_depth_png_is_refused_with_the_rule(tmp_path):
    rgb, _ = _images()
    write_pair(tmp_path, "a", rgb, np.ones((H, W), np.float32))
    cv2.imwrite(str(tmp_path / "a_depth.png"), np.ones((H, W), np.uint8))
    write_intrinsics(tmp_path / "intrinsics.json", INTR)
    with pytest.raises(SourceError, match=r"a_depth\.png: expected a single-channel 16-bit PNG"):
        load_frames(tmp_path)


def test_missing_intrinsics_and_missing_path(tmp_path):
    write_pair(tmp_path, "a", *_images())
    with pytest.raises(SourceError, match=r"a\.png: no intrinsics; expected a_intrinsics\.json or intrinsics\.json"):
        load_frames(tmp_path)
    with pytest.raises(SourceError, match="nowhere: no such file or folder"):
        load_frames(tmp_path / "nowhere")


@pytest.mark.parametrize("rgb_encoding, depth_encoding", [("rgb8", "depth_f32_m"), ("png", "png_depth_u16_mm")])
def test_cli_publishes_the_files_once(tmp_path, zenoh_router, client_session, rgb_encoding, depth_encoding):
    rgb, depth = _images()
    write_pair(tmp_path, "a", rgb, depth, depth_format="npy")
    write_intrinsics(tmp_path / "intrinsics.json", INTR, POSE)
    inbox = Inbox(client_session, Keys().camera_rgbd("bench"), RgbdFrame)
    proc = subprocess.run(
        [sys.executable, "-m", "camera_agent", "--source", "files", str(tmp_path), "--camera", "bench",
         "--rgb-encoding", rgb_encoding, "--depth-encoding", depth_encoding,
         "--mode", "client", "--connect", zenoh_router.endpoint],
        cwd=REPO, env=agent_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    _, frame, _ = inbox.get(timeout_s=10)
    inbox.close()
    assert (frame.rgb.encoding, frame.depth.encoding) == (rgb_encoding, depth_encoding)
    assert frame.intrinsics == INTR and frame.T_world_camera == POSE and frame.camera == "bench"
    np.testing.assert_array_equal(decode_rgb(frame.rgb), rgb)
    np.testing.assert_allclose(decode_depth_m(frame.depth), depth, atol=0.0005 + 1e-6)


def test_cli_reports_a_bad_source_and_exits_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "camera_agent", "--source", "files", str(tmp_path)],
                          cwd=REPO, env=agent_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert f"{tmp_path}: no colour images" in proc.stderr


def test_loop_publishes_again_and_again_until_stopped(tmp_path, client_settings, client_session):
    import threading

    from camera_agent.agent import CameraConfig, run_files
    from shared.session import AgentRuntime

    for name in ("a", "b"):
        write_pair(tmp_path, name, *_images())
    write_intrinsics(tmp_path / "intrinsics.json", INTR)
    frames = load_frames(tmp_path)
    inbox = Inbox(client_session, Keys().camera_rgbd("looped"), RgbdFrame)
    with AgentRuntime(role="camera", ident="loop", settings=client_settings, handle_signals=False) as rt:
        sent = []
        thread = threading.Thread(target=lambda: sent.append(
            run_files(rt, CameraConfig(camera="looped", rate_hz=50.0), frames, loop=True)))
        thread.start()
        try:
            seqs = [inbox.get(timeout_s=10)[1].header.seq for _ in range(6)]  # three rounds of two
        finally:
            rt.stop.set()
            thread.join(10)
            inbox.close()
    assert seqs == sorted(seqs) and len(set(seqs)) == 6
    assert sent and sent[0] >= 6

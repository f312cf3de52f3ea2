"""A subscriber that stops reading never makes the camera queue frames: the
camera process keeps its memory flat and keeps sending to the readers that
do read (frames go out with congestion control DROP; with BLOCK the reader
here waits 5 s for each frame).

The slow subscriber is a process frozen with SIGSTOP, so that its socket
fills up: a Python callback that blocks would not do, as Zenoh then queues
the samples in the subscriber's own process, never pushing back."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from shared.clients.launcher import free_port
from shared.keys import Keys
from shared.messages import RgbdFrame
from shared.session import ZenohSettings, open_session
from tests.helpers.inbox import Inbox
from tests.helpers.processes import REPO, agent_env, stop_process

W, H = 640, 480  # 2.15 MB frames: a few seconds of a queue would be hundreds of MB
RATE_HZ = 30
FRAMES = 90  # three seconds of frames while one subscriber is frozen
FRAME_TIMEOUT_S = 2.0  # well under the 5 s a BLOCK publisher waits for a full link
MAX_GROWTH_MB = 50


def _frame_files(folder: Path) -> Path:
    rng = np.random.default_rng(0)
    cv2.imwrite(str(folder / "f.png"), rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
    np.save(folder / "f_depth.npy", rng.uniform(0.3, 2.0, (H, W)).astype(np.float32))
    (folder / "intrinsics.json").write_text(json.dumps({"fx": 500.0, "fy": 500.0, "cx": 319.5, "cy": 239.5}))
    return folder


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for process {pid}")


@pytest.fixture
def camera(tmp_path):
    """The camera agent looping one 640x480 frame at 30 Hz, listening for peers; yields (process, endpoint)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "camera_agent", "--source", "files", str(_frame_files(tmp_path)), "--loop",
         "--rate", str(RATE_HZ), "--camera", "slow", "--mode", "peer", "--listen", endpoint],
        cwd=REPO, env=agent_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    yield proc, endpoint
    stop_process(proc, timeout_s=10)


def _frozen_subscriber(endpoint: str, key: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "tests.helpers.frozen_subscriber", endpoint, key], cwd=REPO,
                            env=agent_env(), stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline().strip()
    assert line == "ready", f"the subscriber process did not start: {line!r}"
    os.kill(proc.pid, signal.SIGSTOP)
    return proc


def test_a_frozen_subscriber_neither_stalls_nor_swells_the_camera(camera):
    proc, endpoint = camera
    key = Keys().camera_rgbd("slow")
    session = open_session(ZenohSettings(mode="peer", connect=(endpoint,)))  # straight to the camera, as the frozen one
    reader = Inbox(session, key, RgbdFrame)
    frozen = None
    try:
        reader.get(timeout_s=30)  # the camera is up
        frozen = _frozen_subscriber(endpoint, key)
        start_mb = _rss_mb(proc.pid)
        # From the freeze on, every frame must come in time: the frozen socket fills within the first ones.
        seqs = [reader.get(timeout_s=FRAME_TIMEOUT_S)[1].header.seq for _ in range(FRAMES)]
        end_mb = _rss_mb(proc.pid)
    finally:
        if frozen is not None:
            os.kill(frozen.pid, signal.SIGCONT)  # first: closing a session waits for the peers it knows
        reader.close()
        session.close()
        if frozen is not None:
            frozen.stdin.close()
            frozen.wait(10)
    assert proc.poll() is None, proc.stderr.read()
    assert seqs == sorted(seqs)
    assert end_mb - start_mb < MAX_GROWTH_MB, f"camera RSS grew {start_mb:.0f} -> {end_mb:.0f} MB"

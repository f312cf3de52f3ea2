"""Raw frames (2.15 MB, congestion control DROP, as the camera puts them) arrive over mutual TLS through the
cell's router with the CPU busy: Zenoh's default transmit queue lost 22 % of them at 10 Hz here
(bench/bench_frames_tls.py); the sessions the cell builds (shared.session.CELL_TX) must deliver >= 90 %."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from shared.clients.launcher import free_port
from shared.session import CELL_TX, ZenohSettings, build_config, open_session
from tests.helpers.secured import KEYS, make_pki, start_secured_router, stop_secured_router

FRAME_BYTES = 640 * 480 * 3 + 640 * 480 * 4  # rgb8 + f32 depth
FRAMES, RATE_HZ = 30, 10.0
SPINNERS = 2  # the renderer and the reasoner of a cell on the same two cores


class Counter:
    def __init__(self) -> None:
        self.count = 0
        self._cond = threading.Condition()

    def __call__(self, _sample: zenoh.Sample) -> None:
        with self._cond:
            self.count += 1
            self._cond.notify_all()

    def wait_for(self, n: int, *, timeout_s: float) -> int:
        with self._cond:
            self._cond.wait_for(lambda: self.count >= n, timeout_s)
            return self.count


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    return make_pki(tmp_path_factory.mktemp("pki"), "localhost", "127.0.0.1")


def test_the_cell_sessions_queue_a_whole_frame(pki) -> None:
    conf = build_config(ZenohSettings(config_file=str(pki / "camera.json5")))
    for path, value in CELL_TX.items():
        assert str(value) == conf.get_json(path)


def test_raw_frames_arrive_over_tls_with_drop_on_a_busy_machine(pki) -> None:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = start_secured_router(pki, endpoint)
    spinners: list[subprocess.Popen] = []
    try:
        def session(role: str) -> zenoh.Session:
            return open_session(ZenohSettings(connect=(endpoint,), config_file=str(pki / f"{role}.json5")))

        with session("camera") as camera, session("recorder") as recorder:
            key = KEYS.camera_rgbd("overhead")
            got = Counter()
            sub = recorder.declare_subscriber(key, got)
            pub = camera.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP, express=True)
            deadline = time.monotonic() + 15
            while got.wait_for(1, timeout_s=0.1) < 1:  # until the route is up
                assert time.monotonic() < deadline, "no probe ever arrived"
                pub.put(b"probe")
            spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(SPINNERS)]
            frame, before, start = os.urandom(FRAME_BYTES), got.count, time.monotonic()
            for i in range(FRAMES):
                pub.put(frame)
                time.sleep(max(0.0, start + (i + 1) / RATE_HZ - time.monotonic()))  # the camera's pace, not a wait
            delivered = got.wait_for(before + FRAMES, timeout_s=5.0) - before
            pub.undeclare()
            sub.undeclare()
    finally:
        for proc in spinners:
            proc.kill()
            proc.wait()
        stop_secured_router(router)
    assert delivered >= 0.9 * FRAMES, f"{delivered}/{FRAMES} raw frames arrived"

"""A full disk stops the recorder with one line and exit 1, and leaves a file that
``oracle-grasp mcap recover -o`` turns into an indexed recording on another disk."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from shared.session import ZenohSettings, open_session
from tests.helpers.processes import REPO, agent_env

DISK_BYTES = 6 * 1024 * 1024


@pytest.fixture
def small_disk(tmp_path):
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={DISK_BYTES}", "tmpfs", str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {done.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_a_full_disk_stops_the_recorder_with_one_line_and_a_recoverable_file(zenoh_router, small_disk, tmp_path):
    out = small_disk / "cell.mcap"
    rec = subprocess.Popen([sys.executable, "-m", "shared.cli", "record", "--mode", "client", "--connect",
                            zenoh_router.endpoint, "-o", str(out), "--compression", "none"],
                           cwd=REPO, env=agent_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    with open_session(ZenohSettings(mode="client", connect=(zenoh_router.endpoint,))) as session:
        deadline = time.monotonic() + 60
        while rec.poll() is None and time.monotonic() < deadline:
            session.put("oracle/camera/overhead/rgbd", os.urandom(40_000))
            time.sleep(0.02)  # ~2 MB/s: the recorder flushes a few times before the disk is full
    rc = rec.wait(20)
    err = rec.stderr.read()
    assert rc == 1, err
    assert "Traceback" not in err
    final = [line for line in err.splitlines() if line.startswith("oracle-grasp record:")]
    assert len(final) == 1 and "No space left on device" in final[0] and "mcap recover" in final[0]
    active = Path(str(out) + ".active")
    assert active.exists() and not out.exists()
    recovered = tmp_path / "elsewhere" / "cell.mcap"
    recovered.parent.mkdir()
    done = subprocess.run([sys.executable, "-m", "shared.cli", "mcap", "recover", str(active), "-o", str(recovered)],
                          cwd=REPO, env=agent_env(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    from mcap.reader import make_reader

    with open(recovered, "rb") as f:
        count = sum(1 for _ in make_reader(f).iter_messages())
    assert count > 10

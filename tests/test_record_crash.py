"""The recorder as a real process: SIGTERM finishes a clean, indexed file;
after SIGKILL at most the last second is lost, and the next `record` (or
`mcap recover`) turns the leftover ``.active`` into an indexed file."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import zenoh
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader

from shared import codec
from shared.messages import ArmState, Header
from shared.session import open_session
from tests.helpers.processes import REPO, agent_env
from tests.helpers.recording import wait_matched

KEY = "oracle/arm/panda/state"
RATE_HZ = 100.0
LOST_AT_MOST_S = 1.0
# Scheduling slack on a loaded 2-core machine, on top of the one-second flush.
SLACK_S = 0.5


def start_recorder(endpoint: str, output: Path, *extra: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "shared.cli", "record", "-o", str(output), "--mode", "client", "--connect", endpoint,
         *extra],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=REPO, env=agent_env(),
    )
    for line in proc.stderr:  # the recorder logs "recording <keys>" once subscribed
        if "oracle.recorder: recording " in line:
            threading.Thread(target=proc.stderr.read, daemon=True).start()  # keep the pipe drained
            return proc
    raise AssertionError(f"recorder exited ({proc.wait()}) before subscribing")


class PacedPublisher(threading.Thread):
    """Puts ArmStates at RATE_HZ, remembering when each seq was put, until stopped."""

    def __init__(self, session: zenoh.Session) -> None:
        super().__init__(daemon=True)
        self._pub = session.declare_publisher(KEY, congestion_control=zenoh.CongestionControl.BLOCK)
        wait_matched(self._pub)
        self.put_at: dict[int, float] = {}
        self.stop = threading.Event()
        self.reached = threading.Event()
        self.target = 0

    def run(self) -> None:
        seq, start = 0, time.monotonic()
        while not self.stop.is_set():
            msg = ArmState(header=Header.now(seq=seq), arm="panda", q=(0.0,) * 7)
            self._pub.put(codec.encode(msg), encoding=codec.zenoh_encoding(msg))
            self.put_at[seq] = time.monotonic()
            seq += 1
            if seq >= self.target:
                self.reached.set()
            self.stop.wait(max(0.0, start + seq / RATE_HZ - time.monotonic()))  # pacing, not synchronisation
        self._pub.undeclare()


def seqs_in(path: Path, *, indexed: bool) -> list[int]:
    """Header seqs in the file: via the index, or (a file still open) as far as it reads."""
    seqs: list[int] = []
    with open(path, "rb") as stream:
        if indexed:
            reader = make_reader(stream)
            assert reader.get_summary() is not None, "no summary: not an indexed file"
            messages = reader.iter_messages(log_time_order=True)
        else:
            messages = NonSeekingReader(stream).iter_messages(log_time_order=False)
        try:
            for _, _, m in messages:
                seqs.append(codec.decode(m.data, ArmState).header.seq)
        except EndOfFile:
            assert not indexed
    return seqs


def test_sigterm_finishes_a_clean_file(zenoh_router, client_settings, tmp_path):
    output = tmp_path / "clean.mcap"
    proc = start_recorder(zenoh_router.endpoint, output)
    with open_session(client_settings) as session:
        publisher = PacedPublisher(session)
        publisher.target = 50
        publisher.start()
        assert publisher.reached.wait(20)
        publisher.stop.set()
        publisher.join()
    published = len(publisher.put_at)
    # Wait for the recorder's periodic flush to show every message in the .active file.
    deadline = time.monotonic() + 10
    while len(seqs_in(Path(f"{output}.active"), indexed=False)) < published:
        assert time.monotonic() < deadline, "the recorder never flushed what it received"
        time.sleep(0.1)  # polling a file for the flush, bounded by the deadline
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(15) == 0
    assert not Path(f"{output}.active").exists()
    assert seqs_in(output, indexed=True) == list(range(published))


def test_sigkill_loses_at_most_the_last_second(zenoh_router, client_settings, tmp_path):
    output = tmp_path / "crash.mcap"
    active = Path(f"{output}.active")
    proc = start_recorder(zenoh_router.endpoint, output)
    with open_session(client_settings) as session:
        publisher = PacedPublisher(session)
        publisher.target = int(3 * RATE_HZ)  # three seconds of arm state
        publisher.start()
        assert publisher.reached.wait(30)
        proc.kill()
        killed_at = time.monotonic()
        proc.wait(10)
        publisher.stop.set()
        publisher.join()
    assert active.exists() and not output.exists()

    # The next recording in the folder recovers the leftover before it starts.
    again = subprocess.run(
        [sys.executable, "-m", "shared.cli", "record", "-o", str(tmp_path / "next.mcap"), "--duration", "0.1",
         "--mode", "client", "--connect", zenoh_router.endpoint],
        capture_output=True, text=True, cwd=REPO, env=agent_env(), timeout=60,
    )
    assert again.returncode == 0, again.stderr
    assert f"recovered {active}" in again.stderr and not active.exists()
    recovered = seqs_in(output, indexed=True)
    old_enough = [s for s, t in publisher.put_at.items() if t < killed_at - LOST_AT_MOST_S - SLACK_S]
    assert len(old_enough) >= 150
    assert recovered[: len(old_enough)] == old_enough  # in order, none missing
    assert recovered == list(range(len(recovered)))
    lost_s = killed_at - publisher.put_at[recovered[-1]]
    print(f"\nrecorder SIGKILLed: the last {lost_s:.2f} s before the kill lost; {len(recovered)} messages recovered")

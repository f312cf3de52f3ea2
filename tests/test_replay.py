"""Replay onto a real router: keys, window, filters, remap and rate through
the CLI process; loop and pause in process; the playback clock and the
terminal's cbreak mode on their own."""

from __future__ import annotations

import os
import queue
import select
import subprocess
import sys
import termios
import threading
import time

import pytest

from shared import codec
from shared.messages import ArmState, Header
from shared.recording.clock import PlaybackClock
from shared.recording.replay import ReplayConfig, Replayer, remap_key
from shared.recording.terminal import KeyControl
from shared.recording.writer import RecordingWriter, WriterConfig
from shared.session import open_session
from tests.helpers.processes import REPO, agent_env

S = 1_000_000_000
T0 = 1_765_000_000 * S
KEYS = ("oracle/arm/panda/state", "oracle/grasp/overhead", "oracle/grasp/hand", "oracle/camera/overhead/rgbd")


def make_recording(path, *, count: int = 20, step_ns: int = S // 10) -> None:
    """``count`` messages on each of KEYS, ``step_ns`` apart, seq = index."""
    with RecordingWriter(WriterConfig(path=path)) as writer:
        for i in range(count):
            for key in KEYS:
                msg = ArmState(header=Header(seq=i, wall_ns=T0 + i * step_ns), arm="panda", q=(0.0,) * 7)
                writer.write(key, codec.encode(msg), encoding=codec.zenoh_encoding(msg),
                             log_time_ns=T0 + i * step_ns, publish_time_ns=T0 + i * step_ns)


class Collector:
    """(key, seq, arrival time) of every sample on a key expression."""

    def __init__(self, session, key: str) -> None:
        self.items: queue.Queue = queue.Queue()
        self._sub = session.declare_subscriber(key, lambda s: self.items.put(
            (str(s.key_expr), codec.decode(s.payload.to_bytes(), ArmState).header.seq, time.monotonic())))

    def take(self, count: int, timeout_s: float = 20.0) -> list[tuple[str, int, float]]:
        return [self.items.get(timeout=timeout_s) for _ in range(count)]

    def close(self) -> None:
        self._sub.undeclare()


def test_replay_cli_window_filters_remap_and_rate(zenoh_router, client_settings, tmp_path):
    path = tmp_path / "rec.mcap"
    make_recording(path)
    with open_session(client_settings) as session:
        replayed, original = Collector(session, "replayed/**"), Collector(session, "oracle/**")
        proc = subprocess.run(
            [sys.executable, "-m", "shared.cli", "replay", str(path), "--rate", "2", "--start", "0.5",
             "--duration", "1.0", "--keys", "oracle/arm/**", "oracle/grasp/**", "--exclude", "oracle/grasp/hand",
             "--remap", "oracle=replayed", "--mode", "client", "--connect", zenoh_router.endpoint],
            capture_output=True, text=True, cwd=REPO, env=agent_env(), timeout=60,
        )
        assert proc.returncode == 0, proc.stderr
        # Log times in [0.5 s, 1.5 s): seq 5..14, on the two included keys, under the new prefix.
        got = replayed.take(20)
        assert "replayed 20 messages" in proc.stderr
        assert original.items.empty() and replayed.items.empty()
        replayed.close()
        original.close()
    assert sorted((k, seq) for k, seq, _ in got) == sorted(
        (f"replayed/{k}", seq) for k in ("arm/panda/state", "grasp/overhead") for seq in range(5, 15))
    assert [seq for k, seq, _ in got if k.endswith("state")] == list(range(5, 15))
    span_s = got[-1][2] - got[0][2]
    assert 0.35 <= span_s <= 0.9, f"0.9 s of recording at rate 2 took {span_s:.3f} s"


def test_loop_replays_until_stopped(client_settings, tmp_path):
    path = tmp_path / "loop.mcap"
    make_recording(path, count=5, step_ns=S // 100)
    stop = threading.Event()
    with open_session(client_settings) as session, open_session(client_settings) as player:
        collector = Collector(session, "oracle/arm/**")
        replayer = Replayer(player, [path], config=ReplayConfig(loop=True, keys=("oracle/arm/**",), rate=10),
                            stop=stop)
        thread = threading.Thread(target=replayer.run)
        thread.start()
        try:
            got = collector.take(15)
        finally:
            stop.set()
            thread.join(10)
        collector.close()
    assert [seq for _, seq, _ in got] == [0, 1, 2, 3, 4] * 3
    assert replayer.stats.loops >= 3


def test_paused_replay_starts_on_toggle(client_settings, tmp_path):
    path = tmp_path / "paused.mcap"
    make_recording(path, count=3, step_ns=S // 100)
    stop = threading.Event()
    with open_session(client_settings) as session, open_session(client_settings) as player:
        collector = Collector(session, "oracle/arm/**")
        replayer = Replayer(player, [path], config=ReplayConfig(paused=True, keys=("oracle/arm/**",)), stop=stop)
        assert replayer.clock.paused
        thread = threading.Thread(target=replayer.run)
        thread.start()
        assert replayer.clock.toggle() is False
        got = collector.take(3)
        thread.join(10)
        collector.close()
    assert [seq for _, seq, _ in got] == [0, 1, 2] and replayer.stats.published == 3


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_clock_scales_pauses_and_resumes():
    fake = FakeClock()
    clock = PlaybackClock(rate=2.0, clock=fake)
    clock.anchor(T0)
    fake.now += 1.0
    assert clock.position_ns() == T0 + 2 * S
    assert clock.toggle() is True
    fake.now += 5.0  # paused: recording time stands still
    assert clock.position_ns() == T0 + 2 * S
    assert clock.toggle() is False
    fake.now += 0.5
    assert clock.position_ns() == T0 + 3 * S
    stop = threading.Event()
    assert clock.wait_until(T0 + 3 * S, stop) is True  # already due
    stop.set()
    assert clock.wait_until(T0 + 100 * S, stop) is False
    with pytest.raises(ValueError):
        PlaybackClock(rate=0)


def test_remap_replaces_whole_segments_only():
    remap = (("oracle/camera", "sim/camera"), ("oracle", "replayed"))
    assert remap_key("oracle/camera/overhead/rgbd", remap) == "sim/camera/overhead/rgbd"
    assert remap_key("oracle/grasp/overhead", remap) == "replayed/grasp/overhead"
    assert remap_key("oracles/grasp", remap) == "oracles/grasp"


def test_key_control_uses_cbreak_and_restores_the_terminal():
    master, slave = os.openpty()
    with os.fdopen(slave, "r") as tty_in:
        before = termios.tcgetattr(slave)
        pressed: queue.Queue = queue.Queue()
        with KeyControl(pressed.put, stdin=tty_in) as keys:
            assert keys.active
            assert not termios.tcgetattr(slave)[3] & termios.ICANON  # no line buffering: one key is enough
            os.write(master, b" ")
            assert pressed.get(timeout=5) == " "
        assert termios.tcgetattr(slave) == before
    os.close(master)


class Terminal:
    """A pseudo-terminal for a child process: what it writes, keys to press."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        self.text = ""

    def wait_for(self, pattern: str, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        while pattern not in self.text:
            left = deadline - time.monotonic()
            assert left > 0, f"{pattern!r} never shown; the terminal shows {self.text[-400:]!r}"
            ready, _, _ = select.select([self.master], [], [], left)
            if ready:
                try:
                    self.text += os.read(self.master, 4096).decode(errors="replace")
                except OSError:  # the child closed the terminal
                    assert pattern in self.text, self.text[-400:]
        return self.text

    def press(self, key: bytes) -> None:
        os.write(self.master, key)

    def close(self) -> None:
        os.close(self.master)


def drain(collector: Collector, *, quiet_s: float) -> list:
    """What arrives until nothing has for ``quiet_s``."""
    items = []
    while True:
        try:
            items.append(collector.items.get(timeout=quiet_s))
        except queue.Empty:
            return items


def test_space_pauses_and_resumes_a_replay_in_a_terminal(zenoh_router, client_settings, tmp_path):
    """--paused waits for space; space pauses and resumes; the progress line is redrawn in place."""
    path = tmp_path / "tty.mcap"
    make_recording(path, count=30, step_ns=S // 10)  # 3 s on each key
    term = Terminal()
    with open_session(client_settings) as session:
        collector = Collector(session, "oracle/arm/**")
        proc = subprocess.Popen(
            [sys.executable, "-m", "shared.cli", "replay", str(path), "--keys", "oracle/arm/**", "--paused",
             "--mode", "client", "--connect", zenoh_router.endpoint],
            stdin=term.slave, stdout=term.slave, stderr=term.slave, cwd=REPO, env=agent_env(), start_new_session=True)
        os.close(term.slave)
        try:
            term.wait_for("replay PAUSED     0.0/2.9 s  x1  0 msgs  pass 1  (space: pause/resume, q: quit)")
            with pytest.raises(queue.Empty):
                collector.items.get(timeout=0.5)  # --paused: nothing until space
            term.press(b" ")
            taken = collector.take(3)
            term.press(b" ")
            term.wait_for("replay PAUSED")
            taken += drain(collector, quiet_s=0.3)  # what was on its way when the key was read
            with pytest.raises(queue.Empty):
                collector.items.get(timeout=1.0)  # paused: nothing more is put
            term.press(b" ")
            taken += collector.take(30 - len(taken))
            text = term.wait_for("replayed 30 messages")
            assert proc.wait(20) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
            term.close()
        collector.close()
    assert "\r" in text and "replay done" in text and "pass 1" in text
    assert "\x1b[K" in text  # the line is redrawn in place
    assert [seq for _, seq, _ in taken] == list(range(30))
    assert taken[-1][2] - taken[0][2] >= 2.9 + 1.0  # 2.9 s of recording and the pause
    assert text.count("replay playing") >= 2  # redrawn while playing


def test_served_keys_answer_queries_with_the_last_sample_replayed(client_settings, tmp_path):
    path = tmp_path / "served.mcap"
    make_recording(path, count=5, step_ns=S // 100)
    stop = threading.Event()

    def ask(session) -> list[tuple[str, int]]:
        return [(str(r.ok.key_expr), codec.decode(r.ok.payload.to_bytes(), ArmState).header.seq)
                for r in session.get("oracle/grasp/*", timeout=5.0) if r.ok is not None]

    with open_session(client_settings) as session, open_session(client_settings) as player:
        collector = Collector(session, "oracle/grasp/overhead")
        replayer = Replayer(player, [path], stop=stop, config=ReplayConfig(
            keys=("oracle/grasp/**",), serve=("oracle/grasp/overhead",), paused=True, loop=True, rate=10))
        thread = threading.Thread(target=replayer.run)
        thread.start()
        try:
            assert ask(session) == []  # nothing replayed yet: nothing to answer with
            replayer.clock.toggle()
            collector.take(5)
            answers = ask(session)
        finally:
            stop.set()
            thread.join(10)
        collector.close()
    assert [key for key, _ in answers] == ["oracle/grasp/overhead"]  # the hand's key is not served
    assert answers[0][1] in range(5)

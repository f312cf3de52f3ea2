"""Replay: put a recording back on the bus with its original keys, encodings,
payloads and relative timing (scaled by the rate).

Publishers are reliable and block on congestion, so a replay into a slow
subscriber slows down instead of dropping. Before playing, every key about to
be replayed gets its publisher and up to ``wait_subscribers_s`` to see a
subscriber, so the first messages are not put before the routes exist.
Keys named in ``serve`` also answer queries (``get``) with the last sample
replayed on them, as the agent that served them live did (a scene's model).
"""

from __future__ import annotations

import logging
import threading
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import zenoh
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message

from shared.errors import ConfigError
from shared.recording import well_known as wk
from shared.recording.clock import PlaybackClock
from shared.recording.errors import RecordingError
from shared.recording.filters import KeyFilter, parse_key_expressions
from shared.recording.series import read_messages

log = logging.getLogger("oracle.replay")
# How often a long wait (a gap in the recording, a pause) comes back to report progress.
PROGRESS_EVERY_S = 0.25


@dataclass(frozen=True, kw_only=True)
class ReplayConfig:
    """``start_s``/``duration_s``: the window, in seconds from the recording's
    first message; ``remap``: (OLD, NEW) key prefixes, first match wins;
    ``serve``: recorded keys whose last replayed sample answers queries."""

    rate: float = 1.0
    loop: bool = False
    start_s: float = 0.0
    duration_s: float | None = None
    keys: tuple[str, ...] = ()
    exclude: tuple[str, ...] = ()
    remap: tuple[tuple[str, str], ...] = ()
    paused: bool = False
    wait_subscribers_s: float = 1.0
    serve: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not 0 < self.rate <= 1000:
            raise ConfigError(f"--rate {self.rate}: expected in (0, 1000] (1 = recorded speed)")
        if self.start_s < 0:
            raise ConfigError(f"--start {self.start_s}: expected ≥ 0 s from the first message")
        if self.duration_s is not None and self.duration_s <= 0:
            raise ConfigError(f"--duration {self.duration_s}: expected > 0 s")
        if self.wait_subscribers_s < 0:
            raise ConfigError(f"--wait-subscribers {self.wait_subscribers_s}: expected ≥ 0 s")
        parse_key_expressions(self.keys, what="key")
        parse_key_expressions(self.exclude, what="exclude")
        parse_key_expressions(self.serve, what="serve")
        for old, new in self.remap:
            parse_key_expressions((old, new), what="remap")


@dataclass(kw_only=True)
class ReplayStats:
    published: int = 0
    loops: int = 0
    start_ns: int = 0  # window, absolute log times
    end_ns: int = 0
    recording_end_ns: int = 0


def remap_key(key: str, remap: tuple[tuple[str, str], ...]) -> str:
    """``oracle/camera/x`` with (``oracle``, ``lab``) → ``lab/camera/x``; whole segments only."""
    for old, new in remap:
        if key == old:
            return new
        if key.startswith(old + "/"):
            return new + key[len(old):]
    return key


class Replayer:
    """Plays ``paths`` (one recording, or the files of a split one, in order)
    on ``session`` until done or ``stop`` is set. ``on_progress(stats, clock)``
    is called after each message and while paused."""

    def __init__(self, session: zenoh.Session, paths: list[Path], *, config: ReplayConfig,
                 stop: threading.Event, on_progress: Callable[[ReplayStats, PlaybackClock], None] | None = None) -> None:
        self._session = session
        self._paths = [Path(p) for p in paths]
        self.config = config
        self._stop = stop
        self._on_progress = on_progress
        self._filter = KeyFilter(include=config.keys, exclude=config.exclude)
        self._routes: dict[tuple[str, int], tuple[zenoh.Publisher, zenoh.Encoding] | None] = {}
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._served = KeyFilter(include=config.serve) if config.serve else None
        self._last: dict[str, tuple[bytes, zenoh.Encoding]] = {}  # served key -> last sample put
        self._queryables: list[zenoh.Queryable] = []
        self._served_out: set[str] = set()  # the served keys, as replayed (remapped)
        self.clock = PlaybackClock(rate=config.rate, paused=config.paused)
        self.stats = ReplayStats()

    def run(self) -> ReplayStats:
        """Play; returns the stats. Raises RecordingError for an unreadable file."""
        start_ns, channels = self._scan()
        self.stats.start_ns = start_ns + int(self.config.start_s * 1e9)
        self.stats.end_ns = (self.stats.start_ns + int(self.config.duration_s * 1e9)
                             if self.config.duration_s is not None else 2**63 - 1)
        try:
            self._declare(channels)
            while not self._stop.is_set():
                self.clock.anchor(self.stats.start_ns)
                self._play_once()
                self.stats.loops += 1
                if not self.config.loop:
                    break
        finally:
            for declared in [*self._queryables, *self._publishers.values()]:
                declared.undeclare()
            self._queryables.clear()
            self._publishers.clear()
        return self.stats

    def _scan(self) -> tuple[int, list[tuple[Path, Channel]]]:
        """The recording's first log time and every channel, from the summaries."""
        starts, channels = [], []
        for path in self._paths:
            summary = _summary(path)
            if summary.statistics is not None and summary.statistics.message_count:
                starts.append(summary.statistics.message_start_time)
                self.stats.recording_end_ns = max(self.stats.recording_end_ns, summary.statistics.message_end_time)
            channels += [(path, ch) for ch in summary.channels.values()]
        if not starts:
            raise RecordingError(f"{', '.join(map(str, self._paths))}: no messages to replay")
        return min(starts), channels

    def _declare(self, channels: list[tuple[Path, Channel]]) -> None:
        for path, channel in channels:
            self._route(path, channel)
        _wait_matched(list(self._publishers.values()), self.config.wait_subscribers_s)

    def _route(self, path: Path, channel: Channel) -> tuple[zenoh.Publisher, zenoh.Encoding] | None:
        route_key = (str(path), channel.id)
        if route_key not in self._routes:
            key = wk.zenoh_key_of(channel)
            route = None
            if self._filter.accepts(key):
                out = remap_key(key, self.config.remap)
                if out not in self._publishers:
                    self._publishers[out] = self._session.declare_publisher(
                        out, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
                    if self._served is not None and self._served.accepts(key):
                        self._served_out.add(out)
                        self._queryables.append(self._session.declare_queryable(out, self._answer, complete=False))
                route = (self._publishers[out], zenoh.Encoding(wk.zenoh_encoding_of(channel)))
            self._routes[route_key] = route
        return self._routes[route_key]

    def _play_once(self) -> None:
        for path, channel, message in self._messages():
            route = self._route(path, channel)
            if route is None:
                continue
            if not self._wait(message.log_time):
                return
            publisher, encoding = route
            if self._served_out and str(publisher.key_expr) in self._served_out:
                self._last[str(publisher.key_expr)] = (message.data, encoding)
            publisher.put(message.data, encoding=encoding)
            self.stats.published += 1
            if self._on_progress is not None:
                self._on_progress(self.stats, self.clock)

    def _answer(self, query: zenoh.Query) -> None:
        """A query on a served key: the last sample replayed there, if any yet."""
        for key, (payload, encoding) in list(self._last.items()):
            if query.key_expr.intersects(key):
                query.reply(key, payload, encoding=encoding)

    def _wait(self, log_ns: int) -> bool:
        while not self.clock.wait_until(log_ns, self._stop, timeout_s=PROGRESS_EVERY_S):
            if self._stop.is_set():
                return False
            if self._on_progress is not None:
                self._on_progress(self.stats, self.clock)  # keep the line alive while paused or waiting
        return True

    def _messages(self) -> Iterator[tuple[Path, Channel, Message]]:
        return read_messages(self._paths, start_ns=self.stats.start_ns, end_ns=self.stats.end_ns)


def _summary(path: Path):
    try:
        with open(path, "rb") as stream:
            summary = make_reader(stream).get_summary()
    except (OSError, McapError, ValueError) as exc:
        raise RecordingError(f"{path}: cannot read ({exc})") from exc
    if summary is None:
        raise RecordingError(f"{path} has no index (a recording cut short?): run `oracle-grasp mcap recover {path}` first")
    return summary


def _wait_matched(publishers: list[zenoh.Publisher], timeout_s: float) -> None:
    """Wait up to ``timeout_s`` in total for each publisher to see a subscriber."""
    if timeout_s <= 0 or not publishers:
        return
    events = []
    with ExitStack() as listeners:
        for pub in publishers:
            event = threading.Event()
            listener = pub.declare_matching_listener(lambda status, e=event: status.matching and e.set())
            listeners.callback(listener.undeclare)
            if pub.matching_status:
                event.set()
            events.append((pub, event))
        deadline = time.monotonic() + timeout_s
        for pub, event in events:
            if not event.wait(max(0.0, deadline - time.monotonic())):
                log.info("no subscriber on %s yet; replaying it anyway", pub.key_expr)

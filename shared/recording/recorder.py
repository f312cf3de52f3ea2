"""The recorder: every sample on the subscribed keys, in arrival order, into a
:class:`~shared.recording.writer.RecordingWriter`.

The Zenoh callback only copies the sample into a FIFO and returns: a slow
disk costs memory before it costs samples, but only up to ``max_queue_bytes``
(a flood once took the recorder past 1 GB); beyond it samples are dropped,
counted and logged. The queue is monitored (depth and bytes logged past
thresholds, peaks in the stats), and so is the number of keys (each one a
channel in the file: a flood of new names cannot grow it past ``max_keys``).
One writer thread peeks each message's publish time, writes and flushes about
every second.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass

import msgpack
import zenoh

from shared.errors import ConfigError
from shared.recording.filters import FirstMatch, KeyFilter, parse_key_expressions, without_covered
from shared.recording.writer import RecordingWriter

log = logging.getLogger("oracle.recorder")
# The header is the first field of every message (shared.messages): it fits here.
PEEK_BYTES = 256
MAX_TIME_NS = 2**63 - 1
_STOP = object()


@dataclass(frozen=True, kw_only=True)
class RecorderConfig:
    """What to record: ``keys`` are subscribed, samples on ``exclude`` are dropped.
    ``queue_warn_bytes``: the backlog that is logged as a warning (then every doubling)."""

    keys: tuple[str, ...]
    exclude: tuple[str, ...] = ()
    status_interval_s: float = 10.0
    queue_warn_bytes: int = 256 * 1024 * 1024
    max_queue_bytes: int = 1024 * 1024 * 1024
    max_keys: int = 4096

    def __post_init__(self) -> None:
        if not self.keys:
            raise ConfigError("record: give at least one key expression, e.g. --keys 'oracle/**'")
        parse_key_expressions(self.keys, what="key")
        parse_key_expressions(self.exclude, what="exclude")
        if self.status_interval_s <= 0 or self.queue_warn_bytes <= 0:
            raise ConfigError("status interval and queue warning size: expected > 0")
        if self.max_queue_bytes < self.queue_warn_bytes or self.max_keys < 1:
            raise ConfigError(f"max_queue_bytes {self.max_queue_bytes}: expected ≥ queue_warn_bytes "
                              f"({self.queue_warn_bytes}); max_keys {self.max_keys}: expected ≥ 1")


@dataclass(kw_only=True)
class RecorderStats:
    received: int = 0
    excluded: int = 0
    written: int = 0
    queued_bytes: int = 0
    peak_queue_messages: int = 0
    peak_queue_bytes: int = 0
    publish_time_from_receive: int = 0  # messages without a readable header.wall_ns
    dropped_queue_full: int = 0  # samples dropped because max_queue_bytes were queued
    dropped_new_key: int = 0  # samples dropped because max_keys keys were already recorded


def publish_time_ns(payload: bytes) -> int | None:
    """``header.wall_ns`` of a msgpack message, read from its first bytes
    without decoding the rest; None when absent or malformed."""
    unpacker = msgpack.Unpacker(raw=False)
    unpacker.feed(memoryview(payload)[:PEEK_BYTES])
    try:
        for _ in range(unpacker.read_map_header()):
            if unpacker.unpack() != "header":
                unpacker.skip()
                continue
            header = unpacker.unpack()
            wall = header.get("wall_ns") if isinstance(header, dict) else None
            ok = isinstance(wall, int) and not isinstance(wall, bool) and 0 < wall <= MAX_TIME_NS
            return wall if ok else None
    except (msgpack.UnpackException, ValueError, TypeError):
        return None
    return None


class Recorder:
    """Subscribes, queues and writes; a context manager (``stop()`` on exit).

    ``stop`` (optional) is set when the writer fails, so that the caller's
    wait ends; the error is in ``self.error``.
    """

    def __init__(self, session: zenoh.Session, writer: RecordingWriter, *, config: RecorderConfig,
                 stop: threading.Event | None = None) -> None:
        self._session = session
        self._writer = writer
        self.config = config
        self._filter = KeyFilter(exclude=config.exclude)
        self._keys = without_covered(config.keys)
        self._first_match = FirstMatch(self._keys)
        self._recorded_keys: set[str] = set()  # each one a channel in the file: at most max_keys
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._written = threading.Condition()
        self._stop_event = stop
        self._subscribers: list[zenoh.Subscriber] = []
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._next_warn_bytes = config.queue_warn_bytes
        self.stats = RecorderStats()
        self.error: BaseException | None = None

    def __enter__(self) -> "Recorder":
        self._thread.start()
        for index, key in enumerate(self._keys):
            self._subscribers.append(self._session.declare_subscriber(key, self._callback(index)))
        log.info("recording %s%s", ", ".join(self._keys),
                 f" except {', '.join(self.config.exclude)}" if self.config.exclude else "")
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ Zenoh side

    def _callback(self, index: int):
        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            if not self._first_match.owns(index, key):
                return
            if key not in self._recorded_keys:
                if len(self._recorded_keys) >= self.config.max_keys:
                    self._drop("new_key", key)
                    return
                self._recorded_keys.add(key)
            if not self._filter.accepts(key):
                with self._lock:
                    self.stats.excluded += 1
                return
            if self.stats.queued_bytes + len(sample.payload) > self.config.max_queue_bytes:
                self._drop("queue_full", key)
                return
            payload = sample.payload.to_bytes()
            self._queue.put((key, str(sample.encoding), payload, time.time_ns()))
            with self._lock:
                self.stats.received += 1
                self.stats.queued_bytes += len(payload)
                self._watch_backlog()
        return on_sample

    def _drop(self, why: str, key: str) -> None:
        with self._lock:
            self.stats.received += 1
            count = getattr(self.stats, f"dropped_{why}") + 1
            setattr(self.stats, f"dropped_{why}", count)
        if count & (count - 1) == 0:  # the 1st, 2nd, 4th, 8th, ...: a flood logs a few lines, not one per sample
            what = (f"{self.config.max_queue_bytes / 1e6:.0f} MB queued (the disk is too slow)" if why == "queue_full"
                    else f"{self.config.max_keys} keys recorded already (--max-keys)")
            log.warning("recorder: dropped a sample on %s: %s; %d dropped so far", key, what, count)

    def _watch_backlog(self) -> None:
        stats = self.stats
        depth = self._queue.qsize()
        stats.peak_queue_messages = max(stats.peak_queue_messages, depth)
        stats.peak_queue_bytes = max(stats.peak_queue_bytes, stats.queued_bytes)
        if stats.queued_bytes >= self._next_warn_bytes:
            self._next_warn_bytes *= 2
            log.warning("writer behind: %d messages, %.0f MB queued in memory (disk or compression too slow?)",
                        depth, stats.queued_bytes / 1e6)

    # ------------------------------------------------------------------ writer side

    def _run(self) -> None:
        next_status = time.monotonic() + self.config.status_interval_s
        timeout = self._writer.flush_if_due()
        while True:
            try:
                item = self._queue.get(timeout=max(timeout, 0.01))
            except queue.Empty:
                item = None
            if item is _STOP:
                return
            if item is not None:
                try:
                    self._write(item)
                except Exception as exc:  # noqa: BLE001 - a bug here must end the recording loudly, not silently
                    log.exception("recorder: writing failed")
                    self._fail(exc)
            timeout = self._flush()
            if time.monotonic() >= next_status:
                next_status += self.config.status_interval_s
                self._log_status()

    def _write(self, item: tuple[str, str, bytes, int]) -> None:
        key, encoding, payload, log_time_ns = item
        publish = publish_time_ns(payload)
        if self.error is None:
            try:
                self._writer.write(key, payload, encoding=encoding, log_time_ns=log_time_ns,
                                   publish_time_ns=log_time_ns if publish is None else publish)
            except OSError as exc:
                self._fail(exc)
        with self._lock:
            self.stats.queued_bytes -= len(payload)
            self.stats.publish_time_from_receive += publish is None
        with self._written:
            self.stats.written += self.error is None
            self._written.notify_all()

    def _flush(self) -> float:
        try:
            return self._writer.flush_if_due()
        except OSError as exc:
            self._fail(exc)
            return 1.0

    def _fail(self, exc: BaseException) -> None:
        if self.error is None:
            self.error = exc
            log.error("cannot write %s: %s; stopping the recording", self._writer.config.path, exc)
            if self._stop_event is not None:
                self._stop_event.set()

    def _log_status(self) -> None:
        s = self.stats
        log.info("recorded %d messages (%.1f MB written), queue %d messages / %.1f MB (peak %.1f MB)",
                 s.written, self._writer.bytes_written / 1e6, self._queue.qsize(), s.queued_bytes / 1e6,
                 s.peak_queue_bytes / 1e6)

    # ------------------------------------------------------------------ control

    def wait_written(self, count: int, *, timeout_s: float) -> bool:
        """Block until ``count`` messages are written (True) or the timeout (False)."""
        with self._written:
            return self._written.wait_for(lambda: self.stats.written >= count, timeout=timeout_s)

    def stop(self) -> None:
        """Undeclare the subscribers, write what is queued, end the writer thread."""
        for sub in self._subscribers:
            try:
                sub.undeclare()
            except zenoh.ZError:
                pass  # the session is already closed: nothing more can arrive
        self._subscribers.clear()
        if self._thread.is_alive():
            self._queue.put(_STOP)
            self._thread.join()
            log.info("recorder stopped: %d received, %d written, %d excluded, peak queue %d messages / %.1f MB",
                     self.stats.received, self.stats.written, self.stats.excluded,
                     self.stats.peak_queue_messages, self.stats.peak_queue_bytes / 1e6)

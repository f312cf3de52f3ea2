"""Crash-safe MCAP files for recordings.

A file is written as ``NAME.mcap.active`` and renamed to ``NAME.mcap`` when
finished, so a name without the suffix is always a complete, indexed file.
While open, the writer closes its chunk and flushes about every second, so a
crash (SIGKILL, power cut) loses at most that last second and
:mod:`shared.recording.recover` turns the rest into an indexed file. With a
split duration a recording is the series ``NAME_000.mcap``, ``NAME_001.mcap``...
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from mcap.writer import CompressionType, Writer

from shared.errors import ConfigError
from shared.recording import well_known as wk
from shared.recording.errors import RecordingError

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
log = logging.getLogger("oracle.recording")


@dataclass(frozen=True, kw_only=True)
class WriterConfig:
    """Where and how a recording is written.

    ``chunk_size_bytes`` bounds a chunk before compression; the periodic flush
    closes smaller ones. ``metadata`` goes into each file's recording record.
    """

    path: Path
    compression: str = "zstd"
    split_duration_s: float | None = None
    flush_interval_s: float = 1.0
    chunk_size_bytes: int = 4 * 1024 * 1024
    metadata: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.compression not in COMPRESSIONS:
            raise ConfigError(f"compression {self.compression!r}: expected one of {list(COMPRESSIONS)}")
        if Path(self.path).suffix != wk.MCAP_SUFFIX:
            raise ConfigError(f"output {self.path}: expected a file name ending in {wk.MCAP_SUFFIX}")
        if self.split_duration_s is not None and self.split_duration_s <= 0:
            raise ConfigError(f"split duration {self.split_duration_s} s: expected > 0 s (or none)")
        if not 0 < self.flush_interval_s <= 60:
            raise ConfigError(f"flush interval {self.flush_interval_s} s: expected in (0, 60] s")
        if self.chunk_size_bytes < 1024:
            raise ConfigError(f"chunk size {self.chunk_size_bytes} B: expected ≥ 1024 B")

    def file_path(self, index: int) -> Path:
        """The final name of the ``index``-th file of the recording."""
        path = Path(self.path)
        if self.split_duration_s is None:
            return path
        return path.with_name(f"{path.stem}_{index:03d}{wk.MCAP_SUFFIX}")


class McapFile:
    """One open MCAP file of a recording: channels per (key, encoding)."""

    def __init__(self, final: Path, config: WriterConfig, *, index: int) -> None:
        self.final = final
        self.active = wk.active_path(final)
        for existing in (final, self.active):
            if existing.exists():
                raise RecordingError(f"{existing} exists: choose another output name or move it away")
        final.parent.mkdir(parents=True, exist_ok=True)
        self._stream = open(self.active, "wb")
        # Held while writing: recovery leaves a locked .active alone (a live
        # recorder); the kernel drops the lock when the process dies, even by SIGKILL.
        fcntl.flock(self._stream.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        self._mcap = Writer(
            self._stream,
            chunk_size=config.chunk_size_bytes,
            compression=COMPRESSIONS[config.compression],
            # Summary offsets pointing at empty groups are flagged by independent checkers (pymcap-cli's doctor).
            use_summary_offsets=False,
        )
        self._mcap.start(library=wk.library())
        self._mcap.add_metadata(wk.RECORDING_METADATA, {**config.metadata, "split_index": str(index)})
        self._mcap.flush()
        self._channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self.first_log_ns: int | None = None
        self.messages = 0
        self.broken = False  # a write failed (a full disk): the file can only be abandoned, then recovered

    def write(self, key: str, payload: bytes, *, encoding: str, log_time_ns: int, publish_time_ns: int) -> None:
        with self._failing():
            self._write(key, payload, encoding=encoding, log_time_ns=log_time_ns, publish_time_ns=publish_time_ns)

    @contextlib.contextmanager
    def _failing(self) -> Iterator[None]:
        """Mark the file broken when what runs inside raises OSError (and let it raise)."""
        try:
            yield
        except OSError:
            self.broken = True
            raise

    def _write(self, key: str, payload: bytes, *, encoding: str, log_time_ns: int, publish_time_ns: int) -> None:
        channel = self._channels.get((key, encoding))
        if channel is None:
            channel = self._register(key, encoding)
        seq = self._sequence[channel] = (self._sequence[channel] + 1) & 0xFFFFFFFF
        self._mcap.add_message(channel, log_time=log_time_ns, data=payload, publish_time=publish_time_ns, sequence=seq)
        if self.first_log_ns is None:
            self.first_log_ns = log_time_ns
        self.messages += 1

    def _register(self, key: str, encoding: str) -> int:
        channel = self._mcap.register_channel(
            topic=key, message_encoding=wk.message_encoding(encoding), schema_id=0,
            metadata=wk.channel_metadata(key, encoding),
        )
        self._channels[(key, encoding)] = channel
        self._sequence[channel] = 0
        return channel

    def flush(self) -> None:
        with self._failing():
            self._mcap.flush()

    def tell(self) -> int:
        return self._stream.tell()

    def finish(self) -> Path:
        """Write the summary and indexes, close, and drop the ``.active`` suffix."""
        with self._failing():
            self._mcap.finish()
            self._stream.close()
        os.replace(self.active, self.final)
        return self.final

    def abandon(self) -> Path:
        """Close without a summary, keeping ``.active``: what was flushed is recoverable
        (``oracle-grasp mcap recover FILE.mcap.active -o ELSEWHERE.mcap``)."""
        try:
            self._stream.close()  # the buffered tail may not fit: closed all the same
        except OSError:
            pass
        return self.active


class RecordingWriter:
    """Writes samples to a recording: one file, or a series split by log time.

    A context manager; ``close()`` finishes the open file. Not thread-safe:
    one writer thread owns it.
    """

    def __init__(self, config: WriterConfig, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self._clock = clock
        self._index = 0
        self._file: McapFile | None = McapFile(config.file_path(0), config, index=0)
        self._next_flush = clock() + config.flush_interval_s
        self._bytes_closed = 0
        self.paths: list[Path] = []
        self.abandoned: Path | None = None  # the .active file left after a write failed
        log.info("recording to %s", self._file.active)

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def write(self, key: str, payload: bytes, *, encoding: str, log_time_ns: int, publish_time_ns: int) -> None:
        if self._file is None:
            raise RecordingError(f"{self.config.path}: write after close")
        split_ns = self.config.split_duration_s
        first = self._file.first_log_ns
        if split_ns is not None and first is not None and log_time_ns - first >= split_ns * 1e9:
            self._rotate()
        self._file.write(key, payload, encoding=encoding, log_time_ns=log_time_ns, publish_time_ns=publish_time_ns)

    def flush_if_due(self) -> float:
        """Flush when the interval is up; returns the seconds until the next flush."""
        now = self._clock()
        if now >= self._next_flush and self._file is not None:
            self._file.flush()
            self._next_flush = now + self.config.flush_interval_s
        return max(0.0, self._next_flush - now)

    def flush_now(self) -> None:
        """Close the open chunk and flush it to the file now."""
        if self._file is not None:
            self._file.flush()
            self._next_flush = self._clock() + self.config.flush_interval_s

    @property
    def bytes_written(self) -> int:
        return self._bytes_closed + (self._file.tell() if self._file is not None else 0)

    def _rotate(self) -> None:
        assert self._file is not None
        self._finish_current()
        self._index += 1
        self._file = McapFile(self.config.file_path(self._index), self.config, index=self._index)
        log.info("split: now recording to %s", self._file.active)

    def _finish_current(self) -> None:
        assert self._file is not None
        messages = self._file.messages
        if self._file.broken:
            self.abandoned = self._file.abandon()
            self._file = None
            log.warning("left %s as it is (%d messages written): recover it onto a disk with room: oracle-grasp "
                        "mcap recover %s -o OTHER_DISK/%s", self.abandoned, messages, self.abandoned,
                        self.abandoned.name.removesuffix(wk.ACTIVE_SUFFIX))
            return
        try:
            path = self._file.finish()
        except OSError:
            self._finish_current()  # now broken: abandoned, recoverable
            raise
        self._file = None
        self.paths.append(path)
        size = path.stat().st_size
        self._bytes_closed += size
        log.info("finished %s (%d messages, %.1f MB)", path, messages, size / 1e6)

    def close(self) -> None:
        if self._file is not None:
            try:
                self._finish_current()
            except OSError as exc:  # the summary did not fit: the file is left .active, recoverable
                log.error("cannot finish %s: %s", self.config.path, exc)

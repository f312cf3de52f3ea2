"""``oracle-grasp mcap info``: what a recording holds, like ``mcap info``.

An indexed file is summarised from its summary section alone; a file without
one (a crashed recorder's ``.active``) is scanned up to its first incomplete
record, and the output says so.
"""

from __future__ import annotations

import datetime
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata
from mcap.stream_reader import breakup_chunk

from shared.recording import well_known as wk
from shared.recording.errors import RecordingError
from shared.recording.recover import check_magic, read_records


@dataclass(frozen=True, kw_only=True)
class ChannelInfo:
    id: int
    topic: str
    message_encoding: str
    schema: str  # oracle.Grasp/1, or the Zenoh encoding of other payloads
    count: int


@dataclass(frozen=True, kw_only=True)
class ChunkStats:
    count: int = 0
    compressed_bytes: int = 0
    uncompressed_bytes: int = 0


@dataclass(frozen=True, kw_only=True)
class RecordingInfo:
    path: Path
    size_bytes: int
    library: str
    indexed: bool
    start_ns: int
    end_ns: int
    channels: list[ChannelInfo]
    chunks: dict[str, ChunkStats] = field(default_factory=dict)  # compression ("" = none) → stats
    metadata: list[Metadata] = field(default_factory=list)
    note: str = ""

    @property
    def message_count(self) -> int:
        return sum(c.count for c in self.channels)

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9


def read_info(path: Path) -> RecordingInfo:
    """Summarise a recording. Raises RecordingError when it is not an MCAP file."""
    path = Path(path)
    try:
        with open(path, "rb") as stream:
            check_magic(stream, path)
            reader = SeekingReader(stream)
            library = reader.get_header().library
            summary = _summary(reader)
            if summary is None:
                stream.seek(0)
                return _scan(path, stream, library)
            metadata = list(reader.iter_metadata())
    except OSError as exc:
        raise RecordingError(f"cannot read {path}: {exc}") from exc
    stats = summary.statistics
    counts = stats.channel_message_counts if stats else {}
    channels = [_channel_info(ch, counts.get(cid, 0)) for cid, ch in sorted(summary.channels.items())]
    chunks: dict[str, ChunkStats] = {}
    for index in summary.chunk_indexes:
        old = chunks.get(index.compression, ChunkStats())
        chunks[index.compression] = ChunkStats(count=old.count + 1,
                                               compressed_bytes=old.compressed_bytes + index.compressed_size,
                                               uncompressed_bytes=old.uncompressed_bytes + index.uncompressed_size)
    return RecordingInfo(path=path, size_bytes=path.stat().st_size, library=library, indexed=True,
                         start_ns=stats.message_start_time if stats else 0,
                         end_ns=stats.message_end_time if stats else 0,
                         channels=channels, chunks=chunks, metadata=metadata)


def _summary(reader: SeekingReader):
    try:
        return reader.get_summary()
    except (McapError, ValueError, EOFError):
        return None  # no footer or a broken one: scan instead


def _channel_info(channel: Channel, count: int) -> ChannelInfo:
    return ChannelInfo(id=channel.id, topic=channel.topic, message_encoding=channel.message_encoding,
                       schema=wk.schema_label(channel), count=count)


def _scan(path: Path, stream, library: str) -> RecordingInfo:
    channels: dict[int, Channel] = {}
    counts: Counter[int] = Counter()
    metadata: list[Metadata] = []
    times: list[int] = []
    note = "not indexed: scanned up to the end of the readable data; `oracle-grasp mcap recover` makes it indexed"
    for record in read_records(stream):
        if isinstance(record, str):
            note = f"not indexed, {record}; `oracle-grasp mcap recover {path}` makes an indexed copy"
            break
        inner = _inner(record)
        if inner is None:
            note = f"not indexed, stopped at a damaged chunk; `oracle-grasp mcap recover {path}` makes an indexed copy"
            break
        for rec in inner:
            if isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                counts[rec.channel_id] += 1
                times.append(rec.log_time)
            elif isinstance(rec, Metadata):
                metadata.append(rec)
    infos = [_channel_info(ch, counts[cid]) for cid, ch in sorted(channels.items())]
    return RecordingInfo(path=path, size_bytes=path.stat().st_size, library=library, indexed=False,
                         start_ns=min(times, default=0), end_ns=max(times, default=0),
                         channels=infos, metadata=metadata, note=note)


def _inner(record: object) -> list[object] | None:
    if not isinstance(record, Chunk):
        return [record]
    try:
        return breakup_chunk(record, validate_crc=True)
    except (McapError, ValueError, RuntimeError):
        return None


def format_info(info: RecordingInfo) -> str:
    """The text ``oracle-grasp mcap info`` prints."""
    lines = [
        f"file:        {info.path} ({info.size_bytes / 1e6:.2f} MB){'' if info.indexed else '  [NOT INDEXED]'}",
        f"library:     {info.library}",
        f"messages:    {info.message_count}",
        f"duration:    {info.duration_s:.3f} s",
        f"start:       {_iso(info.start_ns)} ({info.start_ns / 1e9:.9f})",
        f"end:         {_iso(info.end_ns)} ({info.end_ns / 1e9:.9f})",
    ]
    if info.note:
        lines.append(f"note:        {info.note}")
    if info.chunks:
        lines.append("compression:")
        for name, c in sorted(info.chunks.items()):
            ratio = 100.0 * c.compressed_bytes / c.uncompressed_bytes if c.uncompressed_bytes else 100.0
            rate = c.compressed_bytes / info.duration_s / 2**20 if info.duration_s else 0.0
            lines.append(f"\t{name or 'none'}: [{c.count} chunks] [{c.uncompressed_bytes / 2**20:.2f} MiB → "
                         f"{c.compressed_bytes / 2**20:.2f} MiB ({ratio:.1f}%)] [{rate:.2f} MiB/s]")
    lines.append(f"channels:    {len(info.channels)}")
    width = max((len(c.topic) for c in info.channels), default=0)
    for c in info.channels:
        rate = c.count / info.duration_s if info.duration_s else 0.0
        lines.append(f"\t({c.id}) {c.topic:<{width}}  {c.count:>8} msgs ({rate:8.2f} Hz)  : {c.schema} [{c.message_encoding}]")
    if info.metadata:
        lines.append("metadata:")
        for m in info.metadata:
            pairs = ", ".join(f"{k}={v}" for k, v in m.metadata.items())
            lines.append(f"\t{m.name}: {pairs}")
    return "\n".join(lines)


def _iso(ns: int) -> str:
    return datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc).isoformat(timespec="microseconds")

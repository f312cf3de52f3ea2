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
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema

from shared.recording import well_known as wk
from shared.recording.errors import RecordingError
from shared.recording.recover import check_magic, chunk_records, read_records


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
    profile: str
    indexed: bool
    start_ns: int
    end_ns: int
    channels: list[ChannelInfo]
    chunks: dict[str, ChunkStats] = field(default_factory=dict)  # compression ("" = none) → stats
    metadata: list[Metadata] = field(default_factory=list)
    attachments: int = 0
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
            header = reader.get_header()
            summary = _summary(reader)
            if summary is None:
                stream.seek(0)
                return _scan(path, stream, header.library, header.profile)
            metadata = list(reader.iter_metadata())
    except OSError as exc:
        raise RecordingError(f"cannot read {path}: {exc}") from exc
    stats = summary.statistics
    counts = stats.channel_message_counts if stats else {}
    channels = [_channel_info(ch, counts.get(cid, 0), summary.schemas.get(ch.schema_id))
                for cid, ch in sorted(summary.channels.items())]
    chunks: dict[str, ChunkStats] = {}
    for index in summary.chunk_indexes:
        old = chunks.get(index.compression, ChunkStats())
        chunks[index.compression] = ChunkStats(count=old.count + 1,
                                               compressed_bytes=old.compressed_bytes + index.compressed_size,
                                               uncompressed_bytes=old.uncompressed_bytes + index.uncompressed_size)
    return RecordingInfo(path=path, size_bytes=path.stat().st_size, library=header.library, profile=header.profile,
                         indexed=True, start_ns=stats.message_start_time if stats else 0,
                         end_ns=stats.message_end_time if stats else 0, channels=channels, chunks=chunks,
                         metadata=metadata, attachments=stats.attachment_count if stats else 0)


def _summary(reader: SeekingReader):
    try:
        return reader.get_summary()
    except (McapError, ValueError, EOFError):
        return None  # no footer or a broken one: scan instead


def _channel_info(channel: Channel, count: int, schema: Schema | None) -> ChannelInfo:
    return ChannelInfo(id=channel.id, topic=channel.topic, message_encoding=channel.message_encoding,
                       schema=wk.schema_label(channel, schema), count=count)


def _scan(path: Path, stream, library: str, profile: str) -> RecordingInfo:
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    attachments = 0
    counts: Counter[int] = Counter()
    metadata: list[Metadata] = []
    times: list[int] = []
    note = "not indexed: scanned up to the end of the readable data; `oracle-grasp mcap recover` makes it indexed"
    for record in read_records(stream):
        if isinstance(record, str):
            note = f"not indexed, {record}; `oracle-grasp mcap recover {path}` makes an indexed copy"
            break
        inner = chunk_records(record) if isinstance(record, Chunk) else [record]
        if inner is None:
            note = f"not indexed, stopped at a damaged chunk; `oracle-grasp mcap recover {path}` makes an indexed copy"
            break
        for rec in inner:
            if isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Attachment):
                attachments += 1
            elif isinstance(rec, Message):
                counts[rec.channel_id] += 1
                times.append(rec.log_time)
            elif isinstance(rec, Metadata):
                metadata.append(rec)
    infos = [_channel_info(ch, counts[cid], schemas.get(ch.schema_id)) for cid, ch in sorted(channels.items())]
    return RecordingInfo(path=path, size_bytes=path.stat().st_size, library=library, profile=profile, indexed=False,
                         start_ns=min(times, default=0), end_ns=max(times, default=0),
                         channels=infos, metadata=metadata, attachments=attachments, note=note)


def format_info(info: RecordingInfo) -> str:
    """The text ``oracle-grasp mcap info`` prints: ``mcap info``'s lines (ratio
    = space saved, as there), plus the file, the note and the metadata."""
    lines = [
        f"file:        {info.path} ({_human_bytes(info.size_bytes)}){'' if info.indexed else '  [NOT INDEXED]'}",
        f"library:     {info.library}",
        f"profile:     {info.profile}",
        f"messages:    {info.message_count}",
        f"duration:    {info.duration_s:.3f} s",
    ]
    if info.message_count:
        lines += [f"start:       {_iso(info.start_ns)} ({_decimal(info.start_ns)})",
                  f"end:         {_iso(info.end_ns)} ({_decimal(info.end_ns)})"]
    if info.note:
        lines.append(f"note:        {info.note}")
    if info.chunks:
        lines.append("compression:")
        total = sum(c.count for c in info.chunks.values())
        for name, c in sorted(info.chunks.items()):
            saved = 100.0 * (1 - c.compressed_bytes / c.uncompressed_bytes) if c.uncompressed_bytes else 0.0
            rate = f" [{_human_bytes(c.compressed_bytes / info.duration_s)}/sec]" if info.duration_s else ""
            lines.append(f"\t{name or 'none'}: [{c.count}/{total} chunks] [{_human_bytes(c.uncompressed_bytes)}/"
                         f"{_human_bytes(c.compressed_bytes)} ({saved:.2f}%)]{rate}")
    lines.append(f"channels:    {len(info.channels)}")
    width = max((len(c.topic) for c in info.channels), default=0)
    count_width = max((len(str(c.count)) for c in info.channels), default=1)
    id_width = max((len(str(c.id)) for c in info.channels), default=1)
    for c in info.channels:
        rate = c.count / info.duration_s if info.duration_s else 0.0
        lines.append(f"\t({c.id}){' ' * (id_width - len(str(c.id)) + 1)}{c.topic:<{width}}  "
                     f"{c.count:>{count_width}} msgs ({rate:.2f} Hz)  : {c.schema} [{c.message_encoding}]")
    lines.append(f"attachments: {info.attachments}")
    lines.append(f"metadata:    {len(info.metadata)}")
    for m in info.metadata:
        pairs = ", ".join(f"{k}={v}" for k, v in m.metadata.items())
        lines.append(f"\t{m.name}: {pairs}")
    return "\n".join(lines)


def _human_bytes(count: float) -> str:
    """1024-based, two decimals: ``14.16 MiB`` (as ``mcap info``)."""
    value, units = float(count), ["B", "KiB", "MiB", "GiB", "TiB"]
    unit = 0
    while value > 1024 and unit < len(units) - 1:
        value /= 1024
        unit += 1
    return f"{value:.2f} {units[unit]}"


def _decimal(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def _iso(ns: int) -> str:
    return datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc).isoformat(timespec="microseconds")

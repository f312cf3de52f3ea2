"""Turn what a crashed recorder left (``NAME.mcap.active``, or any truncated
MCAP) into a valid, indexed file.

Records are read in file order up to the first incomplete or corrupt one
(chunks are checked against their CRC), then rewritten with a fresh summary.
Everything flushed before the crash survives: with the recorder's flush every
second, at most the last second is lost.
"""

from __future__ import annotations

import fcntl
import logging
import os
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Iterator

import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from shared.recording import well_known as wk
from shared.recording.errors import RecordingError

log = logging.getLogger("oracle.recording")
# What a truncated or damaged file can raise while its records are parsed.
_DAMAGE = (McapError, ValueError, struct.error, RuntimeError, EOFError, zstandard.ZstdError)
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}


@dataclass(frozen=True, kw_only=True)
class RecoverResult:
    source: Path
    output: Path
    messages: int
    channels: int
    complete: bool  # the source had its footer: nothing was lost
    stopped_at: str  # why reading stopped ("end of file", "truncated chunk", ...)


class _ExactReads:
    """A file whose short reads raise EndOfFile: a record cut by the crash
    must be rejected, not parsed from the bytes that happen to be there."""

    def __init__(self, stream: IO[bytes]) -> None:
        self._stream = stream

    def read(self, n: int) -> bytes:
        data = self._stream.read(n)
        if len(data) < n:
            raise EndOfFile()
        return data


def default_output(source: Path) -> Path:
    """``NAME.mcap.active`` → ``NAME.mcap``; ``NAME.mcap`` → ``NAME.recovered.mcap``
    (also when the first name is taken)."""
    if source.name.endswith(wk.ACTIVE_SUFFIX):
        final = source.with_name(source.name[: -len(wk.ACTIVE_SUFFIX)])
        if not final.exists():
            return final
        source = final
    stem = source.name[: -len(wk.MCAP_SUFFIX)] if source.name.endswith(wk.MCAP_SUFFIX) else source.name
    return source.with_name(f"{stem}.recovered{wk.MCAP_SUFFIX}")


def recover(source: Path, *, output: Path | None = None) -> RecoverResult:
    """Rewrite the readable part of ``source`` into ``output`` (see :func:`default_output`).

    Raises RecordingError when the source is not an MCAP file or is being
    written by a running recorder (it holds a lock on it).
    """
    source = Path(source)
    output = Path(output) if output is not None else default_output(source)
    if output.exists():
        raise RecordingError(f"{output} exists: pass another output (-o) or move it away")
    partial = output.with_name(output.name + ".recovering")
    with open(source, "rb") as stream:
        _refuse_if_locked(stream, source)
        check_magic(stream, source)
        copier = _Copier(partial)
        try:
            complete, stopped_at = copier.copy(read_records(stream))
            copier.finish({"source": str(source), "stopped_at": stopped_at})
        except BaseException:
            copier.discard()
            raise
    os.replace(partial, output)
    result = RecoverResult(source=source, output=output, messages=copier.messages, channels=len(copier.channels),
                           complete=complete, stopped_at=stopped_at)
    log.debug("recovered %s → %s: %d messages on %d channels (%s)", source, output, result.messages,
              result.channels, stopped_at)
    return result


def is_complete(path: Path) -> bool:
    """True for a finished, indexed MCAP file (closing magic and a readable summary): nothing to recover."""
    try:
        with open(path, "rb") as stream:
            stream.seek(-len(MCAP0_MAGIC), os.SEEK_END)
            if stream.read() != MCAP0_MAGIC:
                return False
            stream.seek(0)
            return make_reader(stream).get_summary() is not None
    except (OSError, *_DAMAGE):
        return False


def recover_leftovers(folder: Path) -> list[RecoverResult]:
    """Recover every ``*.mcap.active`` in ``folder`` that no recorder holds, and
    delete each once its recovered file is written."""
    results = []
    for active in sorted(Path(folder).glob(f"*{wk.MCAP_SUFFIX}{wk.ACTIVE_SUFFIX}")):
        try:
            results.append(recover(active))
        except RecordingError as exc:
            log.warning("left %s alone: %s", active, exc)
            continue
        active.unlink()
    return results


def _refuse_if_locked(stream: IO[bytes], source: Path) -> None:
    try:
        fcntl.flock(stream.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError as exc:
        raise RecordingError(f"{source} is being written by a running recorder; stop it first") from exc


def check_magic(stream: IO[bytes], source: Path) -> None:
    """Raise RecordingError unless ``stream`` starts with the MCAP magic; rewinds it."""
    if stream.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
        raise RecordingError(f"{source} is not an MCAP file (no MCAP magic at its start)")
    stream.seek(0)


def read_records(stream: IO[bytes]) -> Iterator[object]:
    """The records in file order (chunks whole), then one string saying why
    reading stopped early; a Footer when the file is complete."""
    reader = StreamReader(_ExactReads(stream), emit_chunks=True, validate_crcs=True)  # type: ignore[arg-type]
    try:
        yield from reader.records
    except EndOfFile:
        yield "end of file (truncated)"
    except _DAMAGE as exc:
        yield f"damaged record ({type(exc).__name__}: {exc})"


def chunk_records(chunk: Chunk) -> list[object] | None:
    """The records inside ``chunk``; None when its CRC or its compression is damaged."""
    try:
        return breakup_chunk(chunk, validate_crc=True)
    except _DAMAGE:
        return None


class _Copier:
    """Writes the records that survived into a fresh, indexed MCAP file."""

    def __init__(self, path: Path) -> None:
        self._stream = open(path, "wb")
        self._writer: Writer | None = None
        self.path = path
        self.schemas: dict[int, int] = {}
        self.channels: dict[int, int] = {}
        self.messages = 0
        self._started = time.time_ns()

    def copy(self, records: Iterator[object]) -> tuple[bool, str]:
        for record in records:
            if isinstance(record, str):
                return False, record
            if isinstance(record, Footer):
                return True, "end of file (complete)"
            if isinstance(record, Chunk):
                if not self._chunk(record):
                    return False, "damaged chunk (CRC or compression)"
            else:
                self._record(record, compression="zstd")
        return False, "end of file (no footer)"

    def _chunk(self, chunk: Chunk) -> bool:
        inner = chunk_records(chunk)
        if inner is None:
            return False
        for record in inner:
            self._record(record, compression=chunk.compression)
        return True

    def _open(self, compression: str) -> Writer:
        if self._writer is None:
            self._writer = Writer(self._stream, compression=_COMPRESSION.get(compression, CompressionType.ZSTD),
                                  use_summary_offsets=False)
            self._writer.start(library=wk.library())
        return self._writer

    def _record(self, record: object, *, compression: str) -> None:
        writer = self._open(compression)
        if isinstance(record, Schema):
            self.schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
        elif isinstance(record, Channel):
            schema = self.schemas.get(record.schema_id, 0)
            self.channels[record.id] = writer.register_channel(record.topic, record.message_encoding, schema,
                                                               dict(record.metadata))
        elif isinstance(record, Message) and record.channel_id in self.channels:
            writer.add_message(self.channels[record.channel_id], record.log_time, record.data,
                               record.publish_time, record.sequence)
            self.messages += 1
        elif isinstance(record, Metadata):
            writer.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)

    def finish(self, note: dict[str, str]) -> None:
        writer = self._open("zstd")
        writer.add_metadata(wk.RECOVERED_METADATA, {**note, "recovered_at_ns": str(self._started),
                                                     "messages": str(self.messages)})
        writer.finish()
        self._stream.close()

    def discard(self) -> None:
        self._stream.close()
        self.path.unlink(missing_ok=True)

"""Names shared by the writer, replay, info and export: channel metadata keys,
the MCAP message encodings and the metadata record of a recording."""

from __future__ import annotations

import functools
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from mcap.records import Channel, Schema

from shared.codec import ENCODING_PREFIX, format_encoding, parse_encoding

MSGPACK = "msgpack"  # registered MCAP message encoding (mcap spec, well-known encodings)
# Zenoh's own default encoding: what a sample put without one carries.
ZENOH_DEFAULT_ENCODING = "zenoh/bytes"

META_KEY = "zenoh_key"
META_ENCODING = "zenoh_encoding"
META_SCHEMA = "schema_name"
META_VERSION = "schema_version"

RECORDING_METADATA = "oracle-grasp.recording"
RECOVERED_METADATA = "oracle-grasp.recovered"
MCAP_SUFFIX = ".mcap"
ACTIVE_SUFFIX = ".active"


@functools.cache
def package_version() -> str:
    """The installed oracle-grasp version (``0+source`` when run from a checkout); looked up once."""
    try:
        return version("oracle-grasp")
    except PackageNotFoundError:
        return "0+source"


def library() -> str:
    """The MCAP header's ``library`` of every file this package writes."""
    return f"oracle-grasp/{package_version()}"


def message_encoding(zenoh_encoding: str) -> str:
    """The MCAP message encoding of a sample: ``msgpack`` for the cell's
    payloads, otherwise the Zenoh encoding string itself (``image/jpeg``)."""
    if zenoh_encoding == ENCODING_PREFIX or zenoh_encoding.startswith(ENCODING_PREFIX + ";"):
        return MSGPACK
    return zenoh_encoding or ZENOH_DEFAULT_ENCODING


def channel_metadata(key: str, zenoh_encoding: str) -> dict[str, str]:
    """Channel metadata: the Zenoh key and encoding, and the schema when it is one of ours."""
    meta = {META_KEY: key, META_ENCODING: zenoh_encoding}
    parsed = parse_encoding(zenoh_encoding)
    if parsed is not None:
        meta[META_SCHEMA], meta[META_VERSION] = parsed[0], str(parsed[1])
    return meta


def zenoh_encoding_of(channel: Channel) -> str:
    """The Zenoh encoding to put a channel's messages back with."""
    meta = channel.metadata
    if meta.get(META_ENCODING):
        return meta[META_ENCODING]
    if channel.message_encoding == MSGPACK and meta.get(META_SCHEMA) and meta.get(META_VERSION):
        return format_encoding(meta[META_SCHEMA], meta[META_VERSION])
    return channel.message_encoding or ZENOH_DEFAULT_ENCODING


def zenoh_key_of(channel: Channel) -> str:
    return channel.metadata.get(META_KEY) or channel.topic


def schema_label(channel: Channel, schema: Schema | None = None) -> str:
    """``oracle.Grasp/1`` for our schemas, the MCAP schema's name for other
    files' channels (``foxglove.RawImage``), else the encoding (``image/jpeg``)."""
    meta = channel.metadata
    if schema is not None and schema.name:
        return schema.name
    if meta.get(META_SCHEMA):
        return f"{meta[META_SCHEMA]}/{meta.get(META_VERSION, '?')}"
    return meta.get(META_ENCODING) or channel.message_encoding


def active_path(final: Path) -> Path:
    """``NAME.mcap`` → ``NAME.mcap.active``: the name of a file still being written."""
    return final.with_name(final.name + ACTIVE_SUFFIX)

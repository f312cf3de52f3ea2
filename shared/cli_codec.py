"""The zenoh-cli decoder plugin ``msgpack``: one sample → one line of JSON.

Registered as the ``zenoh_cli.codecs.decoders`` entry point ``msgpack``::

    zenoh --connect tcp/127.0.0.1:7447 get -s 'oracle/grasp/**' --decoder msgpack

Blobs never print as megabytes of text: images print as a short summary
(encoding, size, bytes) and large arrays as dtype/shape; small arrays (joint
vectors) print as numbers.
"""

from __future__ import annotations

import json
from typing import Any

import msgpack
import numpy as np

SMALL_ARRAY_ITEMS = 64


def decode_to_json(key: Any, value: bytes) -> str:
    """zenoh-cli decoder: ``(key, payload bytes) -> str``; never raises."""
    raw = bytes(value)
    try:
        body = msgpack.unpackb(raw, raw=False, strict_map_key=False)
    except (ValueError, msgpack.UnpackException, TypeError) as exc:
        return json.dumps({"key": str(key), "error": f"not msgpack ({exc})", "bytes": len(raw)})
    return json.dumps({"key": str(key), "value": summarise(body)}, ensure_ascii=False, default=str)


def summarise(value: Any) -> Any:
    """A JSON-able view of a decoded msgpack value with blobs summarised."""
    if isinstance(value, dict):
        if {"encoding", "width", "height", "data"} <= value.keys() and isinstance(value["data"], bytes):
            return f"<image {value['encoding']} {value['width']}x{value['height']}, {len(value['data'])} bytes>"
        if {"dtype", "shape", "data"} <= value.keys() and isinstance(value["data"], bytes):
            return _array(value)
        return {str(k): summarise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [summarise(v) for v in value]
    if isinstance(value, bytes):
        return f"<{len(value)} bytes>"
    return value


def _array(spec: dict) -> Any:
    try:
        arr = np.frombuffer(spec["data"], dtype=spec["dtype"]).reshape(spec["shape"])
    except (TypeError, ValueError):
        return f"<array {spec.get('dtype')} {spec.get('shape')}, {len(spec['data'])} bytes (inconsistent)>"
    if arr.size <= SMALL_ARRAY_ITEMS:
        return arr.tolist()
    return f"<array {arr.dtype} {list(arr.shape)}, {arr.nbytes} bytes>"

"""The msgpack codec for the wire messages, driven by dataclass type hints.

A message is a frozen dataclass with the class attributes ``SCHEMA``
(``"oracle.Grasp"``) and ``VERSION`` (an int). On the wire it is one msgpack
map holding its fields plus ``"schema"`` and ``"v"``, so that a payload read
without its Zenoh encoding (an MCAP file, the zenoh-cli plugin) still names
itself. Arrays travel as ``{"dtype", "shape", "data"}`` with raw bytes, never
as lists of numbers.

Decoding validates everything against the type hints and raises one
:class:`~shared.errors.SchemaError` naming the schema, the field and what was
expected. Supported hints: ``int``, ``float``, ``str``, ``bool``, ``bytes``,
``numpy.ndarray``, ``tuple[float, ...]`` and fixed tuples, ``list[X]``,
``dict[str, X]``, ``X | None`` and nested dataclasses.
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from typing import Any, TypeVar

import msgpack
import numpy as np

from shared.errors import SchemaError

ENCODING_PREFIX = "application/msgpack"
# Bounds that reject absurd payloads before any allocation is made from them.
MAX_ARRAY_BYTES = 256 * 1024 * 1024
MAX_ARRAY_NDIM = 4
ALLOWED_DTYPES = ("uint8", "uint16", "int32", "int64", "float32", "float64", "bool")

M = TypeVar("M")
_REGISTRY: dict[str, type] = {}


def message(cls: type[M]) -> type[M]:
    """Class decorator: register a top-level message type by its schema name."""
    schema = cls.SCHEMA  # type: ignore[attr-defined]
    if schema in _REGISTRY:
        raise ValueError(f"schema {schema} registered twice")
    _REGISTRY[schema] = cls
    return cls


def registry() -> dict[str, type]:
    """Schema name → message class, for every registered top-level message."""
    return dict(_REGISTRY)


def zenoh_encoding(cls_or_msg: Any) -> str:
    """The Zenoh encoding string of a message type: ``application/msgpack;oracle.Grasp/1``."""
    return f"{ENCODING_PREFIX};{cls_or_msg.SCHEMA}/{cls_or_msg.VERSION}"


def parse_encoding(encoding: str) -> tuple[str, int] | None:
    """``"application/msgpack;oracle.Grasp/1"`` → ``("oracle.Grasp", 1)``; None if not ours."""
    prefix, _, rest = str(encoding).partition(";")
    name, _, version = rest.rpartition("/")
    if prefix != ENCODING_PREFIX or not name or not version.isdigit():
        return None
    return name, int(version)


def encode(msg: Any) -> bytes:
    """Serialise a registered message to msgpack bytes."""
    body = _to_wire(msg)
    body["schema"] = msg.SCHEMA
    body["v"] = msg.VERSION
    return msgpack.packb(body, use_bin_type=True)


def decode(payload: bytes | bytearray | memoryview, cls: type[M] | None = None) -> M:
    """Parse and validate msgpack bytes into a message.

    With ``cls`` the payload must be that schema; without it the schema named
    in the payload picks the class. Raises SchemaError on any mismatch.
    """
    schema_hint = cls.SCHEMA if cls is not None else "payload"  # type: ignore[attr-defined]
    try:
        body = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True)
    except (ValueError, msgpack.UnpackException, TypeError) as exc:
        raise SchemaError(schema_hint, "<root>", "a msgpack map", f"undecodable bytes ({exc})") from exc
    if not isinstance(body, dict):
        raise SchemaError(schema_hint, "<root>", "a msgpack map", type(body).__name__)
    name = body.get("schema")
    if cls is None:
        if name not in _REGISTRY:
            raise SchemaError(schema_hint, "schema", f"one of {sorted(_REGISTRY)}", repr(name))
        cls = _REGISTRY[name]
    if name != cls.SCHEMA:  # type: ignore[attr-defined]
        raise SchemaError(cls.SCHEMA, "schema", repr(cls.SCHEMA), repr(name))  # type: ignore[attr-defined]
    if body.get("v") != cls.VERSION:  # type: ignore[attr-defined]
        raise SchemaError(cls.SCHEMA, "v", f"version {cls.VERSION}", repr(body.get("v")))  # type: ignore[attr-defined]
    return _from_wire(cls, body, cls.SCHEMA, "")  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- encode


def _to_wire(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _to_wire(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        arr = np.ascontiguousarray(value)
        return {"dtype": str(arr.dtype), "shape": list(arr.shape), "data": arr.tobytes()}
    if isinstance(value, (list, tuple)):
        return [_to_wire(v) for v in value]
    if isinstance(value, dict):
        return {k: _to_wire(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value


# --------------------------------------------------------------------------- decode


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _from_wire(cls: type, body: Any, schema: str, path: str) -> Any:
    if not isinstance(body, dict):
        raise SchemaError(schema, path or "<root>", f"a map for {cls.__name__}", type(body).__name__)
    hints = _hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        fpath = f"{path}.{f.name}" if path else f.name
        if f.name not in body:
            has_default = f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            if has_default:
                continue
            raise SchemaError(schema, fpath, f"a value ({_describe(hints[f.name])})", "missing")
        kwargs[f.name] = _value(hints[f.name], body[f.name], schema, fpath)
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        # __post_init__ checks raise ValueError("field: expected ...").
        field, _, expected = str(exc).partition(": ")
        raise SchemaError(schema, f"{path}.{field}" if path else field, expected or str(exc)) from exc


def _value(hint: Any, raw: Any, schema: str, path: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if raw is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _value(inner[0], raw, schema, path)
    if hint is Any:
        return raw
    if hint is bool:
        return _check(raw, bool, schema, path, "a bool")
    if hint is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise SchemaError(schema, path, "an int", _got(raw))
        return raw
    if hint is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise SchemaError(schema, path, "a number", _got(raw))
        return float(raw)
    if hint is str:
        return _check(raw, str, schema, path, "a string")
    if hint is bytes:
        return _check(raw, bytes, schema, path, "bytes")
    if hint is np.ndarray:
        return _array(raw, schema, path)
    if origin is tuple:
        seq = _check(raw, (list, tuple), schema, path, "an array")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_value(args[0], v, schema, f"{path}[{i}]") for i, v in enumerate(seq))
        if len(seq) != len(args):
            raise SchemaError(schema, path, f"{len(args)} values", f"{len(seq)}")
        return tuple(_value(a, v, schema, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, seq)))
    if origin is list:
        seq = _check(raw, (list, tuple), schema, path, "an array")
        return [_value(args[0], v, schema, f"{path}[{i}]") for i, v in enumerate(seq)]
    if origin is dict:
        mapping = _check(raw, dict, schema, path, "a map")
        return {
            _value(args[0], k, schema, f"{path}.<key>"): _value(args[1], v, schema, f"{path}.{k}")
            for k, v in mapping.items()
        }
    if dataclasses.is_dataclass(hint):
        return _from_wire(hint, raw, schema, path)
    raise TypeError(f"unsupported type hint {hint!r} at {schema}.{path}")


def _array(raw: Any, schema: str, path: str) -> np.ndarray:
    spec = _check(raw, dict, schema, path, "an array map {dtype, shape, data}")
    dtype = spec.get("dtype")
    if dtype not in ALLOWED_DTYPES:
        raise SchemaError(schema, f"{path}.dtype", f"one of {list(ALLOWED_DTYPES)}", repr(dtype))
    shape = spec.get("shape")
    if (
        not isinstance(shape, list)
        or len(shape) > MAX_ARRAY_NDIM
        or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape)
    ):
        raise SchemaError(schema, f"{path}.shape", f"a list of at most {MAX_ARRAY_NDIM} sizes ≥ 0", repr(shape))
    itemsize = np.dtype(dtype).itemsize
    nbytes = int(np.prod(shape, dtype=np.float64)) * itemsize if shape else itemsize
    if nbytes > MAX_ARRAY_BYTES:
        raise SchemaError(schema, f"{path}.shape", f"at most {MAX_ARRAY_BYTES} bytes", f"{shape} ({nbytes} bytes)")
    data = spec.get("data")
    if not isinstance(data, bytes):
        raise SchemaError(schema, f"{path}.data", "bytes", _got(data))
    if len(data) != nbytes:
        raise SchemaError(schema, f"{path}.data", f"{nbytes} bytes for {dtype}{shape}", f"{len(data)} bytes")
    return np.frombuffer(data, dtype=dtype).reshape(shape)


def _check(raw: Any, kind: Any, schema: str, path: str, expected: str) -> Any:
    if not isinstance(raw, kind):
        raise SchemaError(schema, path, expected, _got(raw))
    return raw


def _got(raw: Any) -> str:
    if isinstance(raw, (bytes, bytearray)):
        return f"{len(raw)} bytes"
    text = repr(raw)
    return f"{type(raw).__name__} {text[:40]}"


def _describe(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")

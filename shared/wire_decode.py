"""From a decoded msgpack body to a validated message, driven by type hints.

Each class gets a plan once: per field its name, a converter
``(raw, schema, path) -> value`` that checks it, whether it has a default, and
its hint. Supported hints: ``int``, ``float``, ``str``, ``bool``, ``bytes``,
``str`` enums (a protocol word: the member of its wire value), ``numpy.ndarray``, ``tuple[float, ...]`` and fixed tuples, ``list[X]``,
``dict[str, X]``, ``X | None`` and nested dataclasses. Every failure is one
:class:`~shared.errors.SchemaError` naming the schema, the field path
(``T_world_camera.p[1]``) and what was expected.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import types
import typing
from collections.abc import Callable
from typing import Any

import numpy as np

from shared.errors import SchemaError

# Bounds that reject absurd payloads before any allocation is made from them.
MAX_ARRAY_BYTES = 256 * 1024 * 1024
MAX_ARRAY_NDIM = 4
ALLOWED_DTYPES = ("uint8", "uint16", "int32", "int64", "float32", "float64", "bool")

Converter = Callable[[Any, str, str], Any]


@functools.cache
def _plan(cls: type) -> tuple[tuple[str, Converter, bool, Any], ...]:
    hints = typing.get_type_hints(cls)
    return tuple(
        (f.name, _converter(hints[f.name]),
         f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING, hints[f.name])
        for f in dataclasses.fields(cls)
    )


def from_wire(cls: type, body: Any, schema: str, path: str = "") -> Any:
    """The message ``cls`` of a decoded msgpack ``body``; raises SchemaError naming ``schema`` and the field."""
    if not isinstance(body, dict):
        raise SchemaError(schema, path or "<root>", f"a map for {cls.__name__}", type(body).__name__)
    kwargs = {}
    for name, convert, has_default, hint in _plan(cls):
        fpath = f"{path}.{name}" if path else name
        if name not in body:
            if has_default:
                continue
            raise SchemaError(schema, fpath, f"a value ({_describe(hint)})", "missing")
        kwargs[name] = convert(body[name], schema, fpath)
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        # __post_init__ checks raise ValueError("field: expected ...").
        field, _, expected = str(exc).partition(": ")
        raise SchemaError(schema, f"{path}.{field}" if path else field, expected or str(exc)) from exc


@functools.cache
def _converter(hint: Any) -> Converter:
    """The validating converter of one type hint (see the module docstring for the hints supported)."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return _optional(args)
    if hint is Any:
        return lambda raw, schema, path: raw
    if hint in _SCALARS:
        return _SCALARS[hint]
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return _enum(hint)
    if hint is np.ndarray:
        return _array
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        return _sequence(args[0], tuple)
    if origin is tuple:
        return _fixed_tuple(args)
    if origin is list:
        return _sequence(args[0], list)
    if origin is dict:
        return _mapping(args[0], args[1])
    if dataclasses.is_dataclass(hint):
        return lambda raw, schema, path: from_wire(hint, raw, schema, path)

    def unsupported(raw: Any, schema: str, path: str) -> Any:
        raise TypeError(f"unsupported type hint {hint!r} at {schema}.{path}")

    return unsupported


def _optional(args: tuple) -> Converter:
    allows_none = type(None) in args
    inner = _converter([a for a in args if a is not type(None)][0])

    def convert(raw: Any, schema: str, path: str) -> Any:
        if raw is None and allows_none:
            return None
        return inner(raw, schema, path)

    return convert


def _bool(raw: Any, schema: str, path: str) -> bool:
    return _check(raw, bool, schema, path, "a bool")


def _int(raw: Any, schema: str, path: str) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int):
        raise SchemaError(schema, path, "an int", _got(raw))
    return raw


def _float(raw: Any, schema: str, path: str) -> float:
    # NaN and ±inf are no measurement: they slip through every comparison (a NaN angle passed
    # the workspace check and stopped the IK), so the wire refuses them for every float field.
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise SchemaError(schema, path, "a finite number", _got(raw))
    value = float(raw) if isinstance(raw, float) or abs(raw) < 2**63 else math.inf
    if not math.isfinite(value):
        raise SchemaError(schema, path, "a finite number", _got(raw))
    return value


def _str(raw: Any, schema: str, path: str) -> str:
    return _check(raw, str, schema, path, "a string")


def _bytes(raw: Any, schema: str, path: str) -> bytes:
    return _check(raw, bytes, schema, path, "bytes")


def _enum(kind: type[enum.Enum]) -> Converter:
    by_value = {member.value: member for member in kind}
    expected = f"one of {list(by_value)}"

    def convert(raw: Any, schema: str, path: str) -> enum.Enum:
        member = by_value.get(raw) if isinstance(raw, str) else None
        if member is None:
            raise SchemaError(schema, path, expected, _got(raw))
        return member

    return convert


_SCALARS: dict[Any, Converter] = {bool: _bool, int: _int, float: _float, str: _str, bytes: _bytes}
# Types a scalar converter returns unchanged: a sequence made only of values of
# exactly that type is accepted without a call per element (a bool is no int here).
_PASS_THROUGH = frozenset(_SCALARS)


def _exact(seq: Any, hint: Any) -> bool:
    """True when every value of ``seq`` is exactly of type ``hint`` and passes as it is (floats finite)."""
    if hint is float:
        # A comparison is False for NaN, and ±inf fail it: one pass, no call per element.
        return all(v.__class__ is float and -math.inf < v < math.inf for v in seq)
    return all(v.__class__ is hint for v in seq)


def _sequence(item_hint: Any, kind: type) -> Converter:
    item = _converter(item_hint)
    exact = item_hint if item_hint in _PASS_THROUGH else None

    def convert(raw: Any, schema: str, path: str) -> Any:
        seq = _check(raw, (list, tuple), schema, path, "an array")
        if exact is not None and _exact(seq, exact):
            return kind(seq)
        return kind(item(v, schema, f"{path}[{i}]") for i, v in enumerate(seq))

    return convert


def _fixed_tuple(item_hints: tuple) -> Converter:
    items = tuple(_converter(h) for h in item_hints)
    exacts = {h if h in _PASS_THROUGH else None for h in item_hints}
    exact = exacts.pop() if len(exacts) == 1 else None

    def convert(raw: Any, schema: str, path: str) -> tuple:
        seq = _check(raw, (list, tuple), schema, path, "an array")
        if len(seq) != len(items):
            raise SchemaError(schema, path, f"{len(items)} values", f"{len(seq)}")
        if exact is not None and _exact(seq, exact):
            return tuple(seq)
        return tuple(item(v, schema, f"{path}[{i}]") for i, (item, v) in enumerate(zip(items, seq)))

    return convert


def _mapping(key_hint: Any, value_hint: Any) -> Converter:
    key, value = _converter(key_hint), _converter(value_hint)

    def convert(raw: Any, schema: str, path: str) -> dict:
        mapping = _check(raw, dict, schema, path, "a map")
        return {key(k, schema, f"{path}.<key>"): value(v, schema, f"{path}.{k}") for k, v in mapping.items()}

    return convert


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

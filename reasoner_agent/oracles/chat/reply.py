"""Tolerant reading of LMM replies.

The GRP asks for exactly ``GRID_CELL: <n>`` then ``EXPLANATION: <text>``, but
models add markdown (``**GRID_CELL:** 7``), code fences, prose around the
answer, JSON (when a schema constrains the reply), or answer with a
``(column, row)`` pair because the prompt speaks of cells "from (0,0)". This
module turns any of those into a cell number, or says why it could not.

Cells are numbered row-major from the top-left: ``cell = row * cols + col``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

MAX_EXPLANATION_CHARS = 400
MAX_DESCRIPTION_CHARS = 600

_FENCE = re.compile(r"```[a-zA-Z0-9_-]*")
# Markdown that wraps labels: bold/italic stars, double underscores, backticks,
# heading and quote marks at line starts. Single underscores stay (GRID_CELL).
_EMPHASIS = re.compile(r"\*+|__+|`+|^[ \t]*[#>]+", re.MULTILINE)
_LABEL = r"grid[\s_\-]*cell(?:[\s_\-]*(?:number|index|id))?"
_PAIR = r"[\(\[]?\s*(\d+)\s*[,;]\s*(\d+)\s*[\)\]]?"
# A label, then a separator, then either a (col, row) pair or a single number.
_LABELLED = re.compile(
    rf"{_LABEL}\s*(?:is|=|:|-)?\s*(?:#\s*)?(?:{_PAIR}|(\d+))",
    re.IGNORECASE,
)
_COL_ROW = re.compile(r"col(?:umn)?\s*[:=#]?\s*(\d+)\s*(?:,|and)?\s*row\s*[:=#]?\s*(\d+)", re.IGNORECASE)
_ROW_COL = re.compile(r"row\s*[:=#]?\s*(\d+)\s*(?:,|and)?\s*col(?:umn)?\s*[:=#]?\s*(\d+)", re.IGNORECASE)
_CELL_WORD = re.compile(r"\bcell\s*(?:number\s*)?(?:is\s*)?[:#]?\s*(\d+)\b", re.IGNORECASE)
_BARE = re.compile(r"^\s*(\d+)\s*[.)]?\s*$")
_EXPLANATION = re.compile(r"explanation\s*[:=\-]\s*(.+)", re.IGNORECASE | re.DOTALL)
_JSON_OBJECT = re.compile(r"\{.*\}", re.DOTALL)
_JSON_CELL_KEYS = ("grid_cell", "cell", "gridcell", "grid cell")


@dataclass(frozen=True, kw_only=True)
class ParsedReply:
    """A GRP reply read: ``cell`` is None when no valid cell could be read,
    with ``error`` saying why (shown in the CellSelection's ``reason``)."""

    cell: int | None
    explanation: str = ""
    error: str = ""


def parse_cell_reply(text: str, *, cols: int, rows: int) -> ParsedReply:
    """Read the chosen cell of a ``cols`` × ``rows`` grid from a reply.

    Accepts ``GRID_CELL: 7``, ``**GRID_CELL:** 7``, ``GRID_CELL: (2, 1)``
    (read as (column, row)), ``column 2, row 1``, JSON ``{"grid_cell": 7}``,
    a bare number, all inside code fences or prose. When several labelled
    answers appear the last one wins (models that reason aloud conclude last).
    A cell outside ``0 .. cols*rows-1`` is an error, never clamped.
    """
    if cols < 1 or rows < 1:
        raise ValueError(f"grid must have at least one column and row, got {cols}x{rows}")
    raw = text or ""
    plain = _plain(raw)
    if not plain:
        return ParsedReply(cell=None, error="empty reply")
    found = _from_json(raw, cols) or _from_text(plain, cols)
    explanation = _explanation(raw, plain)
    if found is None:
        return ParsedReply(cell=None, explanation=explanation, error=f"no GRID_CELL in reply {_snippet(raw)}")
    cell, how = found
    n = cols * rows
    if not 0 <= cell < n:
        why = f"{how} is outside cells 0..{n - 1} of a {cols}x{rows} grid"
        return ParsedReply(cell=None, explanation=explanation, error=why)
    return ParsedReply(cell=cell, explanation=explanation)


def clean_description(text: str) -> str:
    """The SCP reply as one plain line: fences, markdown and extra space removed."""
    plain = " ".join(_plain(text or "").split())
    return plain[:MAX_DESCRIPTION_CHARS]


def _plain(text: str) -> str:
    return _EMPHASIS.sub("", _FENCE.sub("", text)).strip()


def _pair_cell(col: int, row: int, cols: int) -> int:
    # A column past the grid would alias into the next row; make it invalid instead.
    return row * cols + col if col < cols else -1


def _from_text(plain: str, cols: int) -> tuple[int, str] | None:
    labelled = list(_LABELLED.finditer(plain))
    if labelled:
        m = labelled[-1]
        if m.group(3) is not None:
            return int(m.group(3)), f"GRID_CELL {m.group(3)}"
        col, row = int(m.group(1)), int(m.group(2))
        return _pair_cell(col, row, cols), f"(column {col}, row {row})"
    for pattern, order in ((_COL_ROW, "cr"), (_ROW_COL, "rc")):
        m = pattern.search(plain)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            col, row = (a, b) if order == "cr" else (b, a)
            return _pair_cell(col, row, cols), f"(column {col}, row {row})"
    for pattern in (_CELL_WORD, _BARE):
        m = pattern.search(plain)
        if m:
            return int(m.group(1)), f"cell {m.group(1)}"
    return None


def _from_json(raw: str, cols: int) -> tuple[int, str] | None:
    obj = _json_object(raw)
    if obj is None:
        return None
    for key, value in obj.items():
        if str(key).strip().lower() not in _JSON_CELL_KEYS:
            continue
        if isinstance(value, bool):
            return None
        if isinstance(value, int):
            return value, f"JSON {key}={value}"
        if isinstance(value, str) and value.strip().isdigit():
            return int(value.strip()), f"JSON {key}={value!r}"
        if isinstance(value, (list, tuple)) and len(value) == 2 and all(isinstance(v, int) for v in value):
            return _pair_cell(value[0], value[1], cols), f"JSON {key}={list(value)} as (column, row)"
    return None


def _json_object(raw: str) -> dict | None:
    m = _JSON_OBJECT.search(_FENCE.sub("", raw))
    if not m:
        return None
    try:
        obj = json.loads(m.group(0))
    except ValueError:
        return None
    return obj if isinstance(obj, dict) else None


def _explanation(raw: str, plain: str) -> str:
    obj = _json_object(raw)
    if obj is not None:
        for key, value in obj.items():
            if str(key).strip().lower() in ("explanation", "reason", "reasoning") and isinstance(value, str):
                return _one_line(value)
    m = _EXPLANATION.search(plain)
    if m:
        return _one_line(m.group(1))
    rest = _one_line(_LABELLED.sub("", plain))
    return rest if re.search(r"[A-Za-z]{2}", rest) else ""


def _one_line(text: str) -> str:
    return " ".join(text.split())[:MAX_EXPLANATION_CHARS]


def _snippet(raw: str, limit: int = 80) -> str:
    flat = " ".join(raw.split())
    return repr(flat if len(flat) <= limit else flat[: limit - 3] + "...")

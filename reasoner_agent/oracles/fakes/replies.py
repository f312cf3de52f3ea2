"""What the scripted LMM server reads and how it answers.

:func:`read_request` checks a chat request the way a strict server does
(model, messages, one image as a ``data:`` URL or bare base64, a text
prompt) and keeps what a test wants to assert on. :func:`target_responder`
answers an SCP with a fixed sentence and a GRP with the cell that contains a
fixed point of the view, so that repeated questions over different grids
agree, as a confident model's do; the grid size is read from the prompt.
"""

from __future__ import annotations

import base64
import binascii
import json
import re
import time
from dataclasses import dataclass, field
from typing import Any, Callable

DEFAULT_DESCRIPTION = "A mug with a curved handle on its right side that can be grasped."
IMAGE_MIMES = ("image/png", "image/jpeg")
ERROR_STYLES = ("openai", "vllm_old", "ollama", "text")
_DATA_URL = re.compile(r"^data:(image/[a-z]+);base64,(.+)$", re.DOTALL)
# Ways a GRP prompt states its grid, most specific first; (columns, rows) groups.
_GRID_PATTERNS = (
    (re.compile(r"(\d+)\s*columns?\D{0,20}?(\d+)\s*rows?", re.IGNORECASE), "cr"),
    (re.compile(r"(\d+)\s*rows?\D{0,20}?(\d+)\s*columns?", re.IGNORECASE), "rc"),
    (re.compile(r"columns?\s*[:=]?\s*(\d+)\D{0,20}?rows?\s*[:=]?\s*(\d+)", re.IGNORECASE), "cr"),
    (re.compile(r"\b(\d+)\s*[x×]\s*(\d+)\b(?:\s*grid)?", re.IGNORECASE), "cr"),
)
_CELL_RANGE = re.compile(r"\b0\s*(?:to|and|-|–|\.\.)\s*(\d+)\b")


@dataclass(frozen=True, kw_only=True)
class ChatRequest:
    """One request as the server read it. ``images`` are (mime, bytes);
    ``image_first`` says whether the image came before the text."""

    path: str
    model: str
    prompt: str
    images: list[tuple[str, bytes]]
    image_first: bool
    body: dict[str, Any]
    headers: dict[str, str] = field(default_factory=dict)

    @property
    def is_grp(self) -> bool:
        return "GRID_CELL" in self.prompt


def read_request(path: str, raw: bytes, headers: dict[str, str]) -> ChatRequest:
    """Parse and check a request body; ValueError (→ HTTP 400) says what is wrong."""
    try:
        body = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"request body is not JSON: {exc}") from exc
    if not isinstance(body, dict) or not isinstance(body.get("model"), str) or not body["model"]:
        raise ValueError("request needs a 'model' string")
    messages = body.get("messages")
    if not isinstance(messages, list) or not messages or not all(isinstance(m, dict) for m in messages):
        raise ValueError("request needs a non-empty 'messages' list of objects")
    if path.endswith("/api/chat"):
        prompt, images, first = _ollama_message(messages[-1])
    else:
        prompt, images, first = _openai_message(messages[-1])
    if len(images) > 1:
        raise ValueError(f"this model accepts one image per request, got {len(images)}")
    lowered = {k.lower(): v for k, v in headers.items()}
    return ChatRequest(path=path, model=body["model"], prompt=prompt, images=images, image_first=first,
                       body=body, headers=lowered)


def _openai_message(message: dict[str, Any]) -> tuple[str, list[tuple[str, bytes]], bool]:
    content = message.get("content")
    if isinstance(content, str):
        return content, [], False
    if not isinstance(content, list):
        raise ValueError("messages[-1].content must be a string or a list of content parts")
    texts, images, first = [], [], False
    for i, part in enumerate(content):
        kind = part.get("type") if isinstance(part, dict) else None
        if kind == "text":
            texts.append(str(part.get("text", "")))
        elif kind == "image_url":
            url = (part.get("image_url") or {}).get("url", "")
            images.append(_data_url(url))
            first = first or (i == 0)
        else:
            raise ValueError(f"content part {i}: unknown type {kind!r} (expected 'text' or 'image_url')")
    return "\n".join(texts), images, first


def _ollama_message(message: dict[str, Any]) -> tuple[str, list[tuple[str, bytes]], bool]:
    prompt = message.get("content")
    if not isinstance(prompt, str):
        raise ValueError("messages[-1].content must be a string")
    raw_images = message.get("images") or []
    if not isinstance(raw_images, list):
        raise ValueError("messages[-1].images must be a list of base64 strings")
    images = [(_sniff(data := _b64(img)), data) for img in raw_images]
    return prompt, images, bool(images)


def _data_url(url: str) -> tuple[str, bytes]:
    m = _DATA_URL.match(url or "")
    if not m:
        raise ValueError(f"image_url must be a data:image/...;base64, URL, got {url[:40]!r}")
    mime, data = m.group(1), _b64(m.group(2))
    if mime not in IMAGE_MIMES or _sniff(data) != mime:
        raise ValueError(f"image is declared {mime} but its bytes are {_sniff(data) or 'not an image'}")
    return mime, data


def _b64(text: Any) -> bytes:
    try:
        return base64.b64decode(str(text), validate=True)
    except (binascii.Error, ValueError) as exc:
        raise ValueError(f"image is not valid base64: {exc}") from exc


def _sniff(data: bytes) -> str:
    if data.startswith(b"\x89PNG\r\n\x1a\n"):
        return "image/png"
    if data.startswith(b"\xff\xd8\xff"):
        return "image/jpeg"
    return ""


def grid_from_prompt(prompt: str) -> tuple[int, int] | None:
    """(columns, rows) as a GRP prompt states them, or None."""
    for pattern, order in _GRID_PATTERNS:
        m = pattern.search(prompt)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            return (a, b) if order == "cr" else (b, a)
    return None


def target_responder(*, target: tuple[float, float] = (0.5, 0.5),
                     description: str = DEFAULT_DESCRIPTION) -> Callable[[ChatRequest], str]:
    """SCP → ``description``; GRP → the cell holding ``target`` (fractions of
    the view's width and height), in the paper's reply format."""
    u, v = (min(max(float(t), 0.0), 0.999) for t in target)

    def respond(request: ChatRequest) -> str:
        if not request.is_grp:
            return description
        grid = grid_from_prompt(request.prompt)
        if grid is None:
            m = _CELL_RANGE.search(request.prompt)
            cell = 0 if m is None else int(m.group(1)) // 2  # grid unknown: a middle cell number
            return f"GRID_CELL: {cell}\nEXPLANATION: the grid size was not stated; a middle cell."
        cols, rows = grid
        cell = int(v * rows) * cols + int(u * cols)
        return f"GRID_CELL: {cell}\nEXPLANATION: this cell holds the handle, the most graspable part."

    return respond


def error_body(style: str, status: int, message: str) -> bytes:
    if style == "text":
        return message.encode()
    if style == "vllm_old":
        body: Any = {"object": "error", "message": message, "type": "BadRequestError", "param": None, "code": status}
    elif style == "ollama":
        body = {"error": message}
    else:
        body = {"error": {"message": message, "type": _error_type(status),
                          "param": None, "code": str(status)}}
    return json.dumps(body).encode()


def _error_type(status: int) -> str:
    return "server_error" if status >= 500 else "rate_limit_error" if status == 429 else "invalid_request_error"


def completion_body(path: str, model: str, text: str, seq: int) -> dict[str, Any]:
    if path.endswith("/api/chat"):
        return {"model": model, "created_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "message": {"role": "assistant", "content": text}, "done": True, "done_reason": "stop"}
    return {
        "id": f"chatcmpl-fake-{seq}", "object": "chat.completion", "created": int(time.time()), "model": model,
        "choices": [{"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": 0, "completion_tokens": len(text.split()), "total_tokens": len(text.split())},
    }

"""The ``openai`` oracle: any OpenAI-compatible ``/v1/chat/completions``
server with image input (vLLM, SGLang, llama.cpp server, LM Studio, Ollama's
``/v1``, OpenAI).

One image per request, the image first, then the text (Llama 3.2 Vision
accepts no more and wants this order), as a ``data:`` URL. ``base_url`` is
the API root, as openai-python takes it: ``http://HOST:8000/v1``.

Constrained decoding of the GRP answer (``constrain``):

==================== ==========================================================
``none``             free text, read tolerantly (:mod:`.reply`), re-asked when unusable
``guided_choice``    vLLM ≤ 0.10 ``guided_choice``: one of ``GRID_CELL: k`` (no explanation)
``guided_regex``     vLLM ≤ 0.10 ``guided_regex``: the paper's format, valid cells only
``structured_outputs`` vLLM ≥ 0.10.2 ``structured_outputs: {"regex": ...}``
``json_schema``      ``response_format`` JSON schema, cell as an enum (OpenAI, SGLang, LM Studio, vLLM, Ollama)
==================== ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from reasoner_agent.oracles.chat.oracle import ChatConfig, ChatOracle, cell_regex, grp_schema

DEFAULT_BASE_URL = "http://127.0.0.1:8000/v1"


@dataclass(frozen=True, kw_only=True)
class OpenAIConfig(ChatConfig):
    """:class:`ChatConfig` plus ``extra_body``: fields merged into every request
    body as given (e.g. ``{"top_k": 1}`` or a server's own options)."""

    base_url: str = DEFAULT_BASE_URL
    extra_body: dict[str, Any] = field(default_factory=dict)


def constraint_fields(constrain: str, n_cells: int) -> dict[str, Any]:
    """Request fields that restrict the GRP reply to the valid cells."""
    if constrain == "guided_choice":
        return {"guided_choice": [f"GRID_CELL: {i}" for i in range(n_cells)]}
    if constrain == "guided_regex":
        return {"guided_regex": cell_regex(n_cells)}
    if constrain == "structured_outputs":
        return {"structured_outputs": {"regex": cell_regex(n_cells)}}
    if constrain == "json_schema":
        schema = grp_schema(n_cells)
        return {"response_format": {"type": "json_schema",
                                    "json_schema": {"name": "grid_cell", "strict": True, "schema": schema}}}
    return {}


class OpenAIOracle(ChatOracle):
    """An LMM behind ``POST {base_url}/chat/completions``. Thread-safe."""

    name = "openai"
    path = "chat/completions"
    not_found_hint = "check --base-url: it is the API root and usually ends in /v1; check --model"

    def __init__(self, config: OpenAIConfig) -> None:
        super().__init__(config)
        self.config: OpenAIConfig = config

    def _body(self, *, mime: str, image_b64: str, prompt: str, n_cells: int | None) -> dict[str, Any]:
        c = self.config
        content = [
            {"type": "image_url", "image_url": {"url": f"data:{mime};base64,{image_b64}"}},
            {"type": "text", "text": prompt},
        ]
        body: dict[str, Any] = {
            "model": c.model,
            "messages": [{"role": "user", "content": content}],
            "max_tokens": c.max_tokens,
            "temperature": c.temperature,
            "stream": False,
        }
        if n_cells is not None:
            body.update(constraint_fields(c.constrain, n_cells))
        body.update(c.extra_body)
        return body

    def _reply_text(self, body: Any) -> str:
        content = body["choices"][0]["message"]["content"]
        if content is None:
            raise ValueError("choices[0].message.content is null")
        if isinstance(content, list):  # some servers answer in content parts
            return "".join(part.get("text", "") for part in content if isinstance(part, dict))
        return str(content)

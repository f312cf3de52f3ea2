"""The ``ollama`` oracle: Ollama's native ``POST /api/chat``.

Ollama also serves ``/v1/chat/completions`` (the ``openai`` oracle works
there), but that path cannot set what matters for a vision model on Ollama:
``options.num_ctx`` (the context window; image tokens overflow a small
default and the image is cut silently), ``keep_alive`` (a model unloaded
between the rounds of one grasp costs a reload per round) and ``format``
(a JSON schema restricting the GRP reply to the valid cells). The native
API sets all three per request. Images travel as bare base64 in
``messages[].images``. Ollama runs mllama requests one at a time, so
concurrent picks queue on the server (503 when its queue is full; retried).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from reasoner_agent.oracles.chat.oracle import ChatConfig, ChatOracle, grp_schema
from shared.errors import ConfigError

DEFAULT_BASE_URL = "http://127.0.0.1:11434"
OLLAMA_CONSTRAINTS = ("none", "json_schema")


@dataclass(frozen=True, kw_only=True)
class OllamaConfig(ChatConfig):
    """:class:`ChatConfig` plus Ollama's own knobs. ``base_url`` is the server
    root (no ``/v1``). ``num_ctx`` 0 keeps the model's default;
    ``keep_alive`` is Ollama's duration string ("10m", "-1" = forever)."""

    base_url: str = DEFAULT_BASE_URL
    num_ctx: int = 8192
    keep_alive: str = "10m"
    options: dict[str, Any] = field(default_factory=dict)  # merged into "options" (seed, top_k, ...)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.constrain not in OLLAMA_CONSTRAINTS:
            raise ConfigError(f"constrain {self.constrain!r} for ollama: expected one of {list(OLLAMA_CONSTRAINTS)}")
        if self.base_url.rstrip("/").endswith("/v1"):
            raise ConfigError(f"base_url {self.base_url!r}: the ollama oracle speaks the native API at the server "
                              "root (e.g. http://127.0.0.1:11434); for the /v1 API use --oracle openai")
        if self.num_ctx < 0:
            raise ConfigError(f"num_ctx {self.num_ctx}: expected 0 (model default) or a positive token count")


class OllamaOracle(ChatOracle):
    """An LMM served by Ollama, over ``POST {base_url}/api/chat``. Thread-safe."""

    name = "ollama"
    path = "api/chat"
    not_found_hint = "is the model pulled? run: ollama pull MODEL (and check --base-url, the server root)"

    def __init__(self, config: OllamaConfig) -> None:
        super().__init__(config)
        self.config: OllamaConfig = config

    def _body(self, *, mime: str, image_b64: str, prompt: str, n_cells: int | None) -> dict[str, Any]:
        c = self.config
        options: dict[str, Any] = {"temperature": c.temperature, "num_predict": c.max_tokens}
        if c.num_ctx:
            options["num_ctx"] = c.num_ctx
        options.update(c.options)
        body: dict[str, Any] = {
            "model": c.model,
            "messages": [{"role": "user", "content": prompt, "images": [image_b64]}],
            "stream": False,
            "keep_alive": c.keep_alive,
            "options": options,
        }
        if n_cells is not None and c.constrain == "json_schema":
            body["format"] = grp_schema(n_cells)
        return body

    def _reply_text(self, body: Any) -> str:
        content = body["message"]["content"]
        if content is None:
            raise ValueError("message.content is null")
        return str(content)

"""JSON over HTTP with the retry rules LMM servers expect.

Retries follow openai-python: connection errors, timeouts, 408, 409, 429 and
5xx are retried with exponential backoff and jitter, honouring
``retry-after-ms`` / ``retry-after`` (seconds or an HTTP date); any other 4xx
is final. Error bodies are read in the shapes servers use:
``{"error": {"message": ...}}`` (OpenAI, new vLLM), ``{"object": "error",
"message": ...}`` (old vLLM), ``{"error": "..."}`` (Ollama),
``{"detail": ...}`` (FastAPI servers).

    OracleError
     ├── OracleUnavailable  no answer at all: connection refused, timeouts (after every retry)
     ├── ServerRejected     a 4xx retrying cannot fix (bad model name, bad request, auth)
     └── ServerFailed       429/5xx on every attempt (the caller may skip the pick)
"""

from __future__ import annotations

import email.utils
import json
import logging
import random
import threading
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any

import httpx

from reasoner_agent.oracles.base import OracleError, OracleUnavailable
from shared.errors import ConfigError

log = logging.getLogger("oracle.reasoner.http")

RETRY_STATUSES = frozenset({408, 409, 429})
MAX_DETAIL_CHARS = 300


class ServerRejected(OracleError):
    """The server refused the request with a 4xx that a retry cannot fix."""

    def __init__(self, *, url: str, status: int, detail: str, hint: str = "") -> None:
        self.url, self.status, self.detail = url, status, detail
        super().__init__(f"{url} answered HTTP {status}: {detail}" + (f" ({hint})" if hint else ""))


class ServerFailed(OracleError):
    """The server answered 429 or 5xx to every attempt."""

    def __init__(self, *, url: str, status: int, detail: str, attempts: int) -> None:
        self.url, self.status, self.detail, self.attempts = url, status, detail, attempts
        super().__init__(f"{url} answered HTTP {status} to all {attempts} attempts: {detail}")


@dataclass(frozen=True, kw_only=True)
class RetryPolicy:
    """How often and how long to wait between attempts (all durations in s)."""

    max_retries: int = 2
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 8.0
    max_retry_after_s: float = 60.0  # a longer server-asked wait is cut to this

    def __post_init__(self) -> None:
        if not 0 <= self.max_retries <= 20:
            raise ConfigError(f"max_retries {self.max_retries}: expected 0..20")
        if not 0 <= self.backoff_initial_s <= self.backoff_max_s:
            raise ConfigError("backoff: expected 0 <= backoff_initial_s <= backoff_max_s")
        if self.max_retry_after_s < 0:
            raise ConfigError("max_retry_after_s: expected >= 0")

    def delay_s(self, retry: int, retry_after_s: float | None, rng: random.Random) -> float:
        """Wait before retry number ``retry`` (0-based)."""
        if retry_after_s is not None and retry_after_s >= 0:
            return min(retry_after_s, self.max_retry_after_s)
        base = min(self.backoff_initial_s * 2.0**retry, self.backoff_max_s)
        return base * (1.0 - 0.25 * rng.random())  # jitter so that concurrent picks do not retry in lockstep


@dataclass(frozen=True, kw_only=True)
class JsonReply:
    body: Any
    wait_s: float  # whole time in post(), retries and backoff included
    attempts: int


def retry_after_s(headers: httpx.Headers, *, now: datetime | None = None) -> float | None:
    """The server's requested wait: ``retry-after-ms``, or ``retry-after`` in
    seconds or as an HTTP date; None when absent or unreadable."""
    ms = headers.get("retry-after-ms")
    if ms is not None:
        try:
            return max(0.0, float(ms) / 1000.0)
        except ValueError:
            pass
    value = headers.get("retry-after")
    if value is None:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=timezone.utc)
    return max(0.0, (when - (now or datetime.now(timezone.utc))).total_seconds())


def error_detail(response: httpx.Response) -> str:
    """The server's own words about an error, from any of the common body shapes."""
    try:
        body = response.json()
    except (ValueError, UnicodeDecodeError):
        return _clip(response.text.strip() or response.reason_phrase)
    if not isinstance(body, dict):
        return _clip(json.dumps(body))
    err = body.get("error")
    if isinstance(err, dict):
        parts = [str(err.get("message") or err)]
        parts += [f"{k}={err[k]}" for k in ("type", "code", "param") if err.get(k) not in (None, "")]
        return _clip("; ".join(parts))
    if isinstance(err, str):
        return _clip(err)
    if body.get("object") == "error" or "message" in body:
        return _clip(str(body.get("message", body)))
    if "detail" in body:
        return _clip(json.dumps(body["detail"]) if not isinstance(body["detail"], str) else body["detail"])
    return _clip(json.dumps(body))


def _clip(text: str) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= MAX_DETAIL_CHARS else text[: MAX_DETAIL_CHARS - 3] + "..."


def _reason(err: OracleError) -> str:
    if isinstance(err, ServerFailed):
        return f"HTTP {err.status} ({err.detail})"
    return str(err.__cause__ or err).split(";")[0]


def _retryable(status: int) -> bool:
    return status in RETRY_STATUSES or status >= 500


class JsonClient:
    """POSTs JSON to one server with retries; thread-safe (one httpx pool).

    ``close()`` also cuts short any backoff wait in progress, so that an
    agent shutting down is not held by a server asking for 60 s of patience.
    """

    def __init__(self, *, base_url: str, headers: dict[str, str], connect_timeout_s: float,
                 read_timeout_s: float, retry: RetryPolicy, max_connections: int = 16, what: str = "LMM server") -> None:
        self.base_url = base_url.rstrip("/")
        self.what = what
        self._retry = retry
        self._closed = threading.Event()
        self._rng = random.Random()
        self._rng_lock = threading.Lock()
        timeout = httpx.Timeout(read_timeout_s, connect=connect_timeout_s, pool=read_timeout_s)
        limits = httpx.Limits(max_connections=max_connections, max_keepalive_connections=max_connections)
        self._client = httpx.Client(headers=headers, timeout=timeout, limits=limits)

    def close(self) -> None:
        self._closed.set()
        self._client.close()

    def url(self, path: str) -> str:
        return f"{self.base_url}/{path.lstrip('/')}" if path else self.base_url

    def post(self, path: str, body: dict[str, Any], *, not_found_hint: str = "") -> JsonReply:
        """POST ``body`` to ``base_url/path`` and return the decoded JSON reply.

        Raises OracleUnavailable (no answer after every retry), ServerFailed
        (429/5xx on every attempt), ServerRejected (a final 4xx, with the
        server's error text), OracleError (a 2xx that is not JSON, or closed).
        """
        url = self.url(path)
        start = time.monotonic()
        retries = self._retry.max_retries
        for attempt in range(retries + 1):
            if self._closed.is_set():
                raise OracleError(f"{self.what} client for {url} is closed")
            delay, outcome = self._attempt(url, body, attempt, not_found_hint)
            if isinstance(outcome, JsonReply):
                return JsonReply(body=outcome.body, wait_s=time.monotonic() - start, attempts=attempt + 1)
            if attempt == retries:
                raise outcome
            log.warning("%s %s: %s; retry %d/%d in %.2f s", self.what, url, _reason(outcome), attempt + 1, retries, delay)
            if self._closed.wait(delay):
                raise OracleError(f"{self.what} client for {url} closed while waiting to retry") from outcome
        raise AssertionError("unreachable")

    def _attempt(self, url: str, body: dict[str, Any], attempt: int,
                 not_found_hint: str) -> tuple[float, JsonReply | OracleError]:
        """One try: a reply, or a retryable error with the delay before the next
        try. Final outcomes (a 4xx, a 2xx that is not JSON) are raised here."""
        try:
            response = self._client.post(url, json=body)
        except httpx.TransportError as exc:
            err = OracleUnavailable(
                f"{self.what} at {url} did not answer after {attempt + 1} attempt(s) "
                f"({type(exc).__name__}: {exc or 'no detail'}); check that the server is running and "
                "reachable, that --base-url is right, and that the read timeout allows for the model's "
                "time per request"
            )
            err.__cause__ = exc
            return self._delay(attempt, None), err
        except RuntimeError as exc:  # httpx raises this on a closed client
            raise OracleError(f"{self.what} client for {url} is closed ({exc})") from exc
        status = response.status_code
        if status < 300:
            try:
                return 0.0, JsonReply(body=response.json(), wait_s=0.0, attempts=attempt + 1)
            except (ValueError, UnicodeDecodeError):
                raise ServerRejected(url=url, status=status, detail=f"reply is not JSON: {_clip(response.text)}") from None
        detail = error_detail(response)
        if not _retryable(status):
            hint = not_found_hint if status == 404 else "check the API key" if status in (401, 403) else ""
            raise ServerRejected(url=url, status=status, detail=detail, hint=hint)
        err = ServerFailed(url=url, status=status, detail=detail, attempts=attempt + 1)
        return self._delay(attempt, retry_after_s(response.headers)), err

    def _delay(self, attempt: int, asked_s: float | None) -> float:
        with self._rng_lock:
            return self._retry.delay_s(attempt, asked_s, self._rng)

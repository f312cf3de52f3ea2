"""``oracle-grasp view``: the bus, live in Foxglove, over its WebSocket protocol.

    Zenoh callbacks ──put──▶ Mailbox ──take──▶ worker: rate limit, decode,
      (copy, return)        (newest per         convert (shared.foxglove_bridge),
                             stream key)         log ──▶ foxglove-sdk server ──▶ viewers

The Zenoh side only copies each sample into the mailbox and returns, so the
view never slows the bus, whatever its viewers do; a worker that falls behind
skips to each stream's newest sample. Images are limited to
``max_image_rate_hz`` per key before they are decoded. The server keeps up to
``backlog`` messages per viewer and drops the oldest for one that reads too
slowly (the SDK's per-client queue): a viewer that stalls or vanishes costs
the cell nothing. A stream whose topics no viewer subscribes to is not
decoded. What events show as (a grasp's annotations, pose and overlay, a
plan) is latched: a viewer that subscribes gets the latest one at once, so the first
grasp is not lost while its new topic is being advertised, and a viewer that
connects between picks sees the last one.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable

import foxglove
import zenoh

from shared import codec
from shared.clients.mailbox import BusSample, Mailbox, is_stream
from shared.errors import ConfigError
from shared.foxglove_bridge.channels import Channels
from shared.foxglove_bridge.topics import LOG_TOPIC, TF_TOPIC, ConvertStats, sample_outputs
from shared.keys import Keys
from shared.messages import RgbdFrame, SimModel, SimState, Trajectory
from shared.recording.filters import FirstMatch, KeyFilter, without_covered

log = logging.getLogger("oracle.view")
DEFAULT_PORT = 8765
# Shared by many keys (the latest one says little) or a history (a line sent again is a line twice).
UNLATCHED_TOPICS = frozenset({TF_TOPIC, LOG_TOPIC})


@dataclass(frozen=True, kw_only=True)
class ViewConfig:
    """``keys``: key expressions to show (empty = the whole cell, ``PREFIX/**``);
    ``max_image_rate_hz``: per image key, 0 = every frame; ``backlog``:
    messages queued per viewer before its oldest are dropped."""

    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT  # 0 = any free port
    keys: tuple[str, ...] = ()
    exclude: tuple[str, ...] = ()
    depth: bool = True
    max_image_rate_hz: float = 15.0
    backlog: int = 64
    scene: bool = False
    status_interval_s: float = 10.0

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"--port {self.port}: expected 0..65535 (0 = any free port)")
        if not self.host:
            raise ConfigError("--host: expected an address to listen on, e.g. 127.0.0.1 or 0.0.0.0")
        if self.max_image_rate_hz < 0:
            raise ConfigError(f"--max-image-rate {self.max_image_rate_hz}: expected >= 0 Hz (0 = every frame)")
        if self.backlog < 1:
            raise ConfigError(f"--backlog {self.backlog}: expected >= 1 message")
        if self.status_interval_s <= 0:
            raise ConfigError(f"status interval {self.status_interval_s}: expected > 0 s")
        KeyFilter(include=self.keys, exclude=self.exclude)  # raises ConfigError naming a bad expression


@dataclass(kw_only=True)
class ViewStats:
    converted: ConvertStats = field(default_factory=ConvertStats)  # exported = messages sent per topic
    rate_limited: Counter = field(default_factory=Counter)  # key → images left out by max_image_rate_hz
    unwatched: Counter = field(default_factory=Counter)  # key → samples no viewer subscribed to
    failed: int = 0  # samples whose conversion raised (logged once each kind)


class _Viewers:
    """The server's listener: which viewers are subscribed (for the status line),
    and which topics were just subscribed to (for the latched messages)."""

    def __init__(self, *, on_change: Callable[[], None]) -> None:
        self._lock = threading.Lock()
        self._subscriptions: Counter = Counter()  # client id → channels subscribed
        self._new_topics: set[str] = set()
        self._on_change = on_change

    def on_subscribe(self, client, channel) -> None:
        with self._lock:
            if not self._subscriptions[client.id]:
                log.info("a viewer (client %d) subscribed, first to %s", client.id, channel.topic)
            self._subscriptions[client.id] += 1
            self._new_topics.add(channel.topic)
        self._on_change()

    def on_unsubscribe(self, client, channel) -> None:
        with self._lock:
            self._subscriptions[client.id] -= 1
            if self._subscriptions[client.id] <= 0:
                del self._subscriptions[client.id]
                log.info("viewer (client %d) left", client.id)

    def count(self) -> int:
        with self._lock:
            return len(self._subscriptions)

    def take_new_topics(self) -> set[str]:
        with self._lock:
            topics, self._new_topics = self._new_topics, set()
        return topics


class View:
    """Subscribes to the cell on ``session`` and serves it to Foxglove; a context manager.

    Raises ConfigError when the server cannot listen on ``host:port``.
    """

    def __init__(self, session: zenoh.Session, *, config: ViewConfig, keys: Keys) -> None:
        self.config = config
        self._session = session
        self._keys = keys
        self._exprs = without_covered(config.keys or (keys.everything(),))
        self._filter = KeyFilter(exclude=config.exclude)
        self._first_match = FirstMatch(self._exprs)
        self._mailbox = Mailbox()
        self._context = foxglove.Context()
        self._channels = Channels(self._context)
        self._viewers = _Viewers(on_change=self._mailbox.wake)
        self._latched: dict[str, tuple[Any, int]] = {}  # topic → (latest event message, its log time)
        self._topics: dict[str, set[str]] = {}  # key → the topics it showed as
        self._next_image: dict[str, float] = {}
        self._period_s = 1.0 / config.max_image_rate_hz if config.max_image_rate_hz else 0.0
        self._scene = None
        self._stopping = threading.Event()
        self._worker = threading.Thread(target=self._run, name="view-worker", daemon=True)
        self._subscribers: list[zenoh.Subscriber] = []
        self._server = None
        self._warned: set[str] = set()
        self.stats = ViewStats()

    @property
    def port(self) -> int:
        return self._server.port

    @property
    def mailbox(self) -> Mailbox:
        return self._mailbox

    def __enter__(self) -> "View":
        try:
            self._server = foxglove.start_server(
                name="oracle-grasp", host=self.config.host, port=self.config.port, context=self._context,
                server_listener=self._viewers, message_backlog_size=self.config.backlog)
        except RuntimeError as exc:
            if "in use" in str(exc):
                raise ConfigError(f"port {self.config.port} is in use on {self.config.host} (another view?): "
                                  f"choose another --port") from exc
            raise ConfigError(f"cannot serve on {self.config.host}:{self.config.port}: {exc}") from exc
        try:
            if self.config.scene:
                from shared.foxglove_bridge.scene import SceneDrawer

                self._scene = SceneDrawer()
            self._worker.start()
            for index, expr in enumerate(self._exprs):
                self._subscribers.append(self._session.declare_subscriber(expr, self._callback(index)))
            if self._scene is not None:
                # The arm puts its model once per scene: a view started later asks for the current one.
                self._session.get(self._keys.sim_model(), self._on_model_reply, timeout=5.0)
        except BaseException:
            self.__exit__()  # the server and what was declared go with it
            raise
        log.info("view on ws://%s:%d, showing %s%s", self.config.host, self.port, ", ".join(self._exprs),
                 f" except {', '.join(self.config.exclude)}" if self.config.exclude else "")
        return self

    def __exit__(self, *exc: object) -> None:
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers.clear()
        self._stopping.set()
        self._mailbox.wake()
        if self._worker.is_alive():
            self._worker.join(10)
        self._channels.close()
        if self._server is not None:
            self._server.stop()

    def viewers(self) -> int:
        return self._viewers.count()

    # ------------------------------------------------------------------ Zenoh side: copy and return

    def _callback(self, index: int):
        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            if sample.kind != zenoh.SampleKind.PUT or not self._first_match.owns(index, key):
                return
            if self._filter.accepts(key):
                self._mailbox.put(key, str(sample.encoding), sample.payload.to_bytes(), time.time_ns())
        return on_sample

    # ------------------------------------------------------------------ the worker

    def _run(self) -> None:
        next_status = time.monotonic() + self.config.status_interval_s
        while not self._stopping.is_set():
            for sample in self._mailbox.take(timeout_s=0.5):
                self._show(sample)
            for topic in self._viewers.take_new_topics() & set(self._latched):
                message, log_time_ns = self._latched[topic]
                self._channels.log(topic, message, log_time_ns=log_time_ns)
            if time.monotonic() >= next_status:
                next_status += self.config.status_interval_s
                self._log_status()

    def _show(self, sample: BusSample) -> None:
        try:
            if self._scene is not None and self._feed_scene(sample):
                return
            if not self._due(sample):
                self.stats.rate_limited[sample.key] += 1
                return
            known = self._topics.get(sample.key)
            if known and is_stream(sample.encoding) and not self._channels.watched(known):
                self.stats.unwatched[sample.key] += 1
                return
            outputs = sample_outputs(sample.key, sample.encoding, sample.payload,
                                     receive_time_ns=sample.receive_time_ns, stats=self.stats.converted)
            if outputs and self._scene is not None and _schema(sample.encoding) == Trajectory.SCHEMA:
                plan = codec.decode(sample.payload, Trajectory)
                outputs += self._scene.plan_path(plan, topic=f"/{sample.key}/path")
            self._log(sample, outputs)
        except Exception as exc:  # noqa: BLE001 - one bad sample must not end the view
            self.stats.failed += 1
            kind = f"{sample.key}: {type(exc).__name__}"
            if kind not in self._warned:
                self._warned.add(kind)
                log.warning("cannot show a sample of %s (%s); such samples are skipped", sample.key, exc)

    def _log(self, sample: BusSample, outputs: list) -> None:
        topics = self._topics.setdefault(sample.key, set())
        latch = not is_stream(sample.encoding)
        for topic, message in outputs:
            if not self.config.depth and topic.endswith("/depth"):
                continue
            self._channels.log(topic, message, log_time_ns=sample.receive_time_ns)
            self.stats.converted.exported[topic] += 1
            topics.add(topic)
            if latch and topic not in UNLATCHED_TOPICS:
                self._latched[topic] = (message, sample.receive_time_ns)

    def _due(self, sample: BusSample) -> bool:
        """Images at most ``max_image_rate_hz`` per key, on a grid that tolerates a camera's jitter."""
        if not self._period_s or not _is_image(sample.encoding):
            return True
        now = time.monotonic()
        due = self._next_image.get(sample.key, 0.0)
        if now < due:
            return False
        self._next_image[sample.key] = max(due + self._period_s, now)
        return True

    def _feed_scene(self, sample: BusSample) -> bool:
        """Models and states go to the scene; True when the sample was the scene's alone."""
        if _schema(sample.encoding) not in (SimModel.SCHEMA, SimState.SCHEMA):
            return False
        msg = codec.decode(sample.payload)
        if isinstance(msg, SimModel):
            self._scene.set_model(msg)
            return True
        self._log(sample, self._scene.draw(msg, receive_time_ns=sample.receive_time_ns))
        return True

    def _on_model_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:  # into the mailbox like a put of the model: the worker alone touches the scene
            sample = reply.ok
            self._mailbox.put(str(sample.key_expr), str(sample.encoding), sample.payload.to_bytes(), time.time_ns())

    def _log_status(self) -> None:
        mb = self._mailbox
        log.info("view: %d viewer(s); %d samples in, %d messages out; skipped %d superseded, %d over the image "
                 "rate, %d unwatched; %d malformed", self.viewers(), sum(mb.received.values()),
                 sum(self.stats.converted.exported.values()), sum(mb.superseded.values()),
                 sum(self.stats.rate_limited.values()), sum(self.stats.unwatched.values()),
                 self.stats.converted.malformed)


def _schema(encoding: str) -> str | None:
    parsed = codec.parse_encoding(encoding)
    return parsed[0] if parsed else None


def _is_image(encoding: str) -> bool:
    return _schema(encoding) == RgbdFrame.SCHEMA or encoding.startswith("image/")

"""Foxglove channels created on first use, typed by the first message of their topic."""

from __future__ import annotations

import json
from typing import Any

import foxglove
import foxglove.channels as fc

from shared.foxglove_bridge.topics import JsonMessage

_TYPED = {
    "RawImage": fc.RawImageChannel, "CompressedImage": fc.CompressedImageChannel,
    "CameraCalibration": fc.CameraCalibrationChannel, "ImageAnnotations": fc.ImageAnnotationsChannel,
    "JointStates": fc.JointStatesChannel, "FrameTransforms": fc.FrameTransformsChannel,
    "PoseInFrame": fc.PoseInFrameChannel, "Log": fc.LogChannel, "SceneUpdate": fc.SceneUpdateChannel,
}


class Channels:
    """The channels of one context (an MCAP file or a WebSocket server), one per topic.

    A topic's schema is fixed by its first message: Foxglove's protobuf
    schema for Foxglove messages, the message's JSON Schema for a
    :class:`JsonMessage`. Logging another type on it raises TypeError.
    """

    def __init__(self, context: foxglove.Context) -> None:
        self._context = context
        self._channels: dict[str, Any] = {}

    def log(self, topic: str, message: Any, *, log_time_ns: int | None = None) -> None:
        """Log on ``topic`` (created now if new); ``log_time_ns`` None = now."""
        channel = self._channels.get(topic) or self._create(topic, message)
        if isinstance(message, JsonMessage):
            channel.log(message.value, log_time=log_time_ns)
        else:
            channel.log(message, log_time=log_time_ns)

    def watched(self, topics: set[str]) -> bool:
        """Whether a sink (a subscribed viewer, an open file) takes any of ``topics``;
        True for a topic that has no channel yet (its first message creates it)."""
        return any(topic not in self._channels or self._channels[topic].has_sinks() for topic in topics)

    def topics(self) -> list[str]:
        return sorted(self._channels)

    def close(self) -> None:
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()

    def _create(self, topic: str, message: Any) -> Any:
        if isinstance(message, JsonMessage):
            schema = foxglove.Schema(name=message.schema["title"], encoding="jsonschema",
                                     data=json.dumps(message.schema).encode())
            channel = foxglove.Channel(topic, schema=schema, message_encoding="json", context=self._context)
        else:
            kind = _TYPED.get(type(message).__name__)
            if kind is None:
                raise TypeError(f"no Foxglove channel for {type(message).__name__}; expected one of {sorted(_TYPED)}")
            channel = kind(topic, context=self._context)
        self._channels[topic] = channel
        return channel

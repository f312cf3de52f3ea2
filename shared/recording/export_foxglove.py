"""``oracle-grasp mcap export FILE --foxglove OUT.mcap``: a recording people can
open in Foxglove.

The cell's msgpack channels show in Foxglove only as raw messages, so the
export rewrites what can be seen into Foxglove's own schemas (protobuf, via
``foxglove-sdk``): frames as RawImage/CompressedImage plus CameraCalibration,
grasps as ImageAnnotations, arm state as JointStates, camera, gripper and grasp
poses as FrameTransforms on ``/tf``, overlay JPEGs as CompressedImage. Log
times stay those of the recording. Other schemas are left out and counted.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import foxglove
import foxglove.channels as fc
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from mcap.exceptions import McapError
from mcap.reader import make_reader

from shared import codec
from shared.errors import SchemaError
from shared.messages import ArmState, Grasp, RgbdFrame
from shared.recording import foxglove_convert as conv
from shared.recording import well_known as wk
from shared.recording.errors import RecordingError

log = logging.getLogger("oracle.recording")
TF_TOPIC = "/tf"
_CHANNEL_TYPES = {
    "RawImage": fc.RawImageChannel, "CompressedImage": fc.CompressedImageChannel,
    "CameraCalibration": fc.CameraCalibrationChannel, "ImageAnnotations": fc.ImageAnnotationsChannel,
    "JointStates": fc.JointStatesChannel, "FrameTransforms": fc.FrameTransformsChannel,
}
Output = tuple[str, Any]  # (topic, Foxglove message)
_COMPRESSIONS = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4}  # any other name: none


@dataclass(kw_only=True)
class ExportStats:
    exported: Counter = field(default_factory=Counter)  # topic → messages written
    skipped: Counter = field(default_factory=Counter)  # schema or encoding → messages left out
    malformed: int = 0


def _frame_outputs(key: str, frame: RgbdFrame) -> list[Output]:
    optical = conv.optical_frame(frame.camera)
    out = [(f"/{key}/rgb", conv.image(frame.rgb, stamp_ns=frame.header.stamp_ns, frame_id=optical)),
           (f"/{key}/calibration", conv.calibration(frame)),
           (TF_TOPIC, conv.camera_transforms(frame))]
    if frame.depth is not None:
        out.append((f"/{key}/depth", conv.image(frame.depth, stamp_ns=frame.header.stamp_ns, frame_id=optical)))
    return out


def _grasp_outputs(key: str, grasp: Grasp) -> list[Output]:
    out = [(f"/{key}/annotations", conv.grasp_annotations(grasp))]
    if grasp.status == "ok" and grasp.p_world is not None:  # a grasp without depth has no point in the world
        out.append((TF_TOPIC, conv.grasp_transforms(grasp)))
    return out


def _arm_outputs(key: str, state: ArmState) -> list[Output]:
    return [(f"/{key}/joints", conv.joint_states(state)), (TF_TOPIC, conv.gripper_transforms(state))]


CONVERTERS: dict[str, Callable[[str, Any], list[Output]]] = {
    RgbdFrame.SCHEMA: _frame_outputs, Grasp.SCHEMA: _grasp_outputs, ArmState.SCHEMA: _arm_outputs,
}


class _Channels:
    """Foxglove channels of one export, created on first use, typed by message."""

    def __init__(self, context: foxglove.Context) -> None:
        self._context = context
        self._channels: dict[str, Any] = {}

    def log(self, topic: str, message: Any, *, log_time_ns: int) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            kind = _CHANNEL_TYPES[type(message).__name__]
            channel = self._channels[topic] = kind(topic, context=self._context)
        channel.log(message, log_time=log_time_ns)


def export_foxglove(source: Path, output: Path, *, compression: str = "zstd") -> ExportStats:
    """Write ``output`` from ``source``; raises RecordingError for an unreadable
    source or an existing output."""
    source, output = Path(source), Path(output)
    if output.exists():
        raise RecordingError(f"{output} exists: choose another --foxglove name or move it away")
    options = MCAPWriteOptions(compression=_COMPRESSIONS.get(compression))
    context = foxglove.Context()
    stats = ExportStats()
    writer = foxglove.open_mcap(output, context=context, writer_options=options)
    try:
        channels = _Channels(context)
        for key, encoding, payload, log_time in _samples(source):
            for topic, message in _convert(key, encoding, payload, log_time, stats):
                channels.log(topic, message, log_time_ns=log_time)
                stats.exported[topic] += 1
        writer.write_metadata(wk.RECORDING_METADATA, {"exported_from": str(source)})
    except BaseException:
        writer.close()
        output.unlink(missing_ok=True)  # no half export left behind to be mistaken for a whole one
        raise
    writer.close()
    log.info("exported %s → %s: %d messages on %d topics; left out %s", source, output,
             sum(stats.exported.values()), len(stats.exported), dict(stats.skipped) or "nothing")
    return stats


def _samples(source: Path) -> Iterator[tuple[str, str, bytes, int]]:
    try:
        with open(source, "rb") as stream:
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=True):
                yield wk.zenoh_key_of(channel), wk.zenoh_encoding_of(channel), message.data, message.log_time
    except (OSError, McapError, ValueError) as exc:
        raise RecordingError(f"cannot read {source} ({exc}); if it was cut short, run "
                             f"`oracle-grasp mcap recover {source}` first") from exc


def _convert(key: str, encoding: str, payload: bytes, log_time_ns: int, stats: ExportStats) -> list[Output]:
    parsed = codec.parse_encoding(encoding)
    if parsed is None:
        if encoding in ("image/jpeg", "image/png"):
            # An overlay carries no header: its receive time is the best stamp there is.
            image = foxglove.messages.CompressedImage(timestamp=conv.timestamp(log_time_ns), data=payload,
                                                      format=encoding.split("/")[1])
            return [(f"/{key}", image)]
        stats.skipped[encoding] += 1
        return []
    converter = CONVERTERS.get(parsed[0])
    if converter is None:
        stats.skipped[parsed[0]] += 1
        return []
    try:
        return converter(key, codec.decode(payload))
    except SchemaError:
        stats.malformed += 1  # recorded as it came; nothing to show
        return []

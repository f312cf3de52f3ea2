"""``oracle-grasp mcap export FILE --foxglove OUT.mcap``: a recording people can
open in Foxglove.

The cell's msgpack channels show in Foxglove only as raw messages, so the
export rewrites what can be seen into Foxglove's own schemas with the
conversions the live view uses (:mod:`shared.foxglove_bridge`): frames as
RawImage/CompressedImage plus CameraCalibration, grasps as ImageAnnotations
and PoseInFrame, arm state as JointStates, camera, gripper and grasp poses as
FrameTransforms on ``/tf``, plans as plot data, pick results and commands as
log lines on ``/log``, overlay JPEGs as CompressedImage. Log times stay those
of the recording. Other schemas are left out and counted.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Iterator

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from mcap.exceptions import McapError
from mcap.reader import make_reader

from shared.foxglove_bridge.channels import Channels
from shared.foxglove_bridge.topics import ConvertStats, sample_outputs
from shared.recording import well_known as wk
from shared.recording.errors import RecordingError

log = logging.getLogger("oracle.recording")
_COMPRESSIONS = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4}  # any other name: none


def export_foxglove(source: Path, output: Path, *, compression: str = "zstd") -> ConvertStats:
    """Write ``output`` from ``source``; raises RecordingError for an unreadable
    source or an existing output."""
    source, output = Path(source), Path(output)
    if output.exists():
        raise RecordingError(f"{output} exists: choose another --foxglove name or move it away")
    options = MCAPWriteOptions(compression=_COMPRESSIONS.get(compression))
    context = foxglove.Context()
    stats = ConvertStats()
    writer = foxglove.open_mcap(output, context=context, writer_options=options)
    try:
        channels = Channels(context)
        for key, encoding, payload, log_time in _samples(source):
            for topic, message in sample_outputs(key, encoding, payload, receive_time_ns=log_time, stats=stats):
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

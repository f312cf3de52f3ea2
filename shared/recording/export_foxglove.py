"""``oracle-grasp mcap export FILE [FILE ...] --foxglove OUT.mcap``: a recording
people can open in Foxglove (the files of a split recording make one export).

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

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from shared.foxglove_bridge.channels import Channels
from shared.foxglove_bridge.topics import ConvertStats, sample_outputs
from shared.recording import well_known as wk
from shared.recording.errors import RecordingError
from shared.recording.series import read_messages

log = logging.getLogger("oracle.recording")
_COMPRESSIONS = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4}  # any other name: none


def export_foxglove(source: Path | list[Path], output: Path, *, compression: str = "zstd") -> ConvertStats:
    """Write ``output`` from ``source``: one file, or the files of one split
    recording (read as one, in log-time order). Raises RecordingError for an
    unreadable source or an existing output."""
    sources = [Path(p) for p in source] if isinstance(source, (list, tuple)) else [Path(source)]
    output = Path(output)
    if output.exists():
        raise RecordingError(f"{output} exists: choose another --foxglove name or move it away")
    options = MCAPWriteOptions(compression=_COMPRESSIONS.get(compression))
    context = foxglove.Context()
    stats = ConvertStats()
    writer = foxglove.open_mcap(output, context=context, writer_options=options)
    try:
        channels = Channels(context)
        for _, channel, message in read_messages(sources):
            key, encoding, log_time = wk.zenoh_key_of(channel), wk.zenoh_encoding_of(channel), message.log_time
            for topic, shown in sample_outputs(key, encoding, message.data, receive_time_ns=log_time, stats=stats):
                channels.log(topic, shown, log_time_ns=log_time)
                stats.exported[topic] += 1
        writer.write_metadata(wk.RECORDING_METADATA, {"exported_from": " ".join(map(str, sources))})
    except BaseException:
        writer.close()
        output.unlink(missing_ok=True)  # no half export left behind to be mistaken for a whole one
        raise
    writer.close()
    # The CLI prints the table; the log only keeps it for debugging.
    log.debug("exported %s → %s: %d messages on %d topics", " ".join(map(str, sources)), output,
              sum(stats.exported.values()), len(stats.exported))
    return stats

"""One bus sample → the Foxglove topics and messages it shows as.

Topics are the Zenoh key with a leaf per view of it (``/oracle/camera/overhead/rgbd/rgb``,
``…/depth``, ``…/calibration``; ``/oracle/grasp/overhead/annotations``, ``…/pose``;
``/oracle/arm/panda/state/joints``; ``/oracle/arm/panda/trajectory/plan``), plus
two shared ones: ``/tf`` (every transform) and ``/log`` (pick results, arm
commands and failed grasps as log lines). Overlay JPEGs keep their key as
topic. Used alike by the live view and the MCAP export.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable

import foxglove.messages as fm

from shared import codec
from shared.errors import SchemaError
from shared.foxglove_bridge import convert as conv
from shared.messages import ArmCommand, ArmState, Grasp, PickResult, RgbdFrame, Trajectory

TF_TOPIC = "/tf"
LOG_TOPIC = "/log"
# The reasoner's overlays: plain images on the bus, no msgpack around them.
IMAGE_ENCODINGS = {"image/jpeg": "jpeg", "image/png": "png"}


@dataclass(frozen=True, kw_only=True)
class JsonMessage:
    """A message for a JSON channel: its JSON Schema (``title`` is the schema's name) and value."""

    schema: dict
    value: dict


Output = tuple[str, Any]  # (topic, Foxglove message or JsonMessage)


@dataclass(kw_only=True)
class ConvertStats:
    exported: Counter = field(default_factory=Counter)  # topic → messages written or sent
    skipped: Counter = field(default_factory=Counter)  # schema or encoding → samples with nothing to show
    malformed: int = 0


def _frame_outputs(key: str, frame: RgbdFrame) -> list[Output]:
    stamp = frame.header.stamp_ns
    optical = conv.optical_frame(frame.camera)
    out = [(f"/{key}/rgb", conv.image(frame.rgb, stamp_ns=stamp, frame_id=optical)),
           (f"/{key}/calibration", conv.calibration(frame)),
           (TF_TOPIC, conv.camera_transforms(frame.camera, frame.T_world_camera, stamp_ns=stamp))]
    if frame.depth is not None:
        out.append((f"/{key}/depth", conv.image(frame.depth, stamp_ns=stamp, frame_id=optical)))
    return out


def _grasp_outputs(key: str, grasp: Grasp) -> list[Output]:
    out = [(f"/{key}/annotations", conv.grasp_annotations(grasp))]
    if grasp.status == "ok" and grasp.p_camera is not None:  # a grasp without depth has no point in space
        out += [(f"/{key}/pose", conv.grasp_pose(grasp)), (TF_TOPIC, conv.grasp_transforms(grasp))]
    else:
        out.append((LOG_TOPIC, fm.Log(timestamp=conv.timestamp(grasp.header.stamp_ns), level=fm.LogLevel.Warning,
                                      message=f"no grasp on {grasp.frame.camera}: {grasp.error or grasp.status}",
                                      name=grasp.oracle or "reasoner")))
    return out


def _arm_outputs(key: str, state: ArmState) -> list[Output]:
    return [(f"/{key}/joints", conv.joint_states(state)), (TF_TOPIC, conv.gripper_transforms(state))]


def _trajectory_outputs(key: str, plan: Trajectory) -> list[Output]:
    return [(f"/{key}/plan", JsonMessage(schema=conv.TRAJECTORY_PLOT_SCHEMA, value=conv.trajectory_plot(plan)))]


def _result_outputs(_key: str, result: PickResult) -> list[Output]:
    return [(LOG_TOPIC, conv.pick_log(result))]


def _command_outputs(key: str, command: ArmCommand) -> list[Output]:
    arm = key.rsplit("/", 2)[-2]  # PREFIX/arm/{arm}/command: the command names no arm itself
    return [(LOG_TOPIC, conv.command_log(command, arm=arm))]


CONVERTERS: dict[str, Callable[[str, Any], list[Output]]] = {
    RgbdFrame.SCHEMA: _frame_outputs, Grasp.SCHEMA: _grasp_outputs, ArmState.SCHEMA: _arm_outputs,
    Trajectory.SCHEMA: _trajectory_outputs, PickResult.SCHEMA: _result_outputs, ArmCommand.SCHEMA: _command_outputs,
}


def sample_outputs(key: str, encoding: str, payload: bytes, *, receive_time_ns: int,
                   stats: ConvertStats) -> list[Output]:
    """What one sample shows as; [] (counted in ``stats``) for what has no Foxglove view or does not decode.

    ``receive_time_ns`` stamps what carries no header of its own (the overlays).
    """
    parsed = codec.parse_encoding(encoding)
    if parsed is None:
        if encoding in IMAGE_ENCODINGS:
            return [(f"/{key}", fm.CompressedImage(timestamp=conv.timestamp(receive_time_ns), data=payload,
                                                   format=IMAGE_ENCODINGS[encoding]))]
        stats.skipped[encoding] += 1
        return []
    converter = CONVERTERS.get(parsed[0])
    if converter is None:
        stats.skipped[parsed[0]] += 1
        return []
    try:
        return converter(key, codec.decode(payload))
    except (SchemaError, ValueError, TypeError, OverflowError):
        # Undecodable, or values no Foxglove schema holds: nothing to show; the sample is left as it came.
        stats.malformed += 1
        return []

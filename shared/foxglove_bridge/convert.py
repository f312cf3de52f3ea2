"""The cell's messages as Foxglove messages (``foxglove-sdk``'s protobuf schemas).

Conventions: each image has the frame ``{camera}_optical`` (OpenCV: x right,
y down, z forward), a child of ``{camera}`` (MuJoCo: looks along −z, +y up)
rotated by π about x; camera and gripper poses are transforms from ``world``.
A grasp is the frame ``grasp_{camera}``, a child of the optical frame: origin
at the grasp point, x along the grasp axis in the image plane (the fingers
close along y), z along the camera ray (the approach).
Message timestamps are the headers' ``stamp_ns`` (world time), so grasp
annotations carry the time of the frame they were computed on and Foxglove
draws them over that frame.
"""

from __future__ import annotations

import math

import foxglove.messages as fm
import numpy as np

from shared.images import decode_depth_m
from shared.messages import (
    RAW_IMAGE_BYTES_PER_PIXEL, ArmCommand, ArmState, Grasp, Image, PickResult, Pose, RgbdFrame, Trajectory,
)

WORLD_FRAME = "world"
# MuJoCo camera frame → optical frame: π about x, as (x, y, z, w).
_OPTICAL = fm.Quaternion(x=1.0, y=0.0, z=0.0, w=0.0)
# Raw encodings by their Foxglove (ROS) names; bytes per pixel come from the wire contract.
_RAW_ENCODINGS = {"rgb8": "rgb8", "bgr8": "bgr8", "mono8": "mono8", "depth_f32_m": "32FC1", "depth_u16_mm": "16UC1"}
AXIS_HALF_LENGTH_PX = 40.0
FINGER_HALF_LENGTH_PX = 15.0
_RED, _GREEN, _BLUE, _YELLOW = (fm.Color(r=1, g=0.1, b=0.1, a=1), fm.Color(r=0.1, g=0.9, b=0.2, a=1),
                                fm.Color(r=0.2, g=0.5, b=1, a=1), fm.Color(r=1, g=0.85, b=0.1, a=1))
_ROUND_COLOURS = {"initial": fm.Color(r=1, g=1, b=1, a=0.8), "crop": fm.Color(r=0.3, g=0.9, b=1, a=0.9),
                  "orientation": fm.Color(r=1, g=0.5, b=1, a=0.9), "full": fm.Color(r=1, g=1, b=0.3, a=0.9)}


def timestamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def optical_frame(camera: str) -> str:
    return f"{camera}_optical"


def image(img: Image, *, stamp_ns: int, frame_id: str) -> fm.RawImage | fm.CompressedImage:
    """A raw image as RawImage (bytes as they are), JPEG/PNG colour as
    CompressedImage, 16-bit depth PNG decoded to float metres (32FC1)."""
    ts = timestamp(stamp_ns)
    if img.encoding in _RAW_ENCODINGS:
        return fm.RawImage(timestamp=ts, frame_id=frame_id, width=img.width, height=img.height,
                           encoding=_RAW_ENCODINGS[img.encoding],
                           step=img.width * RAW_IMAGE_BYTES_PER_PIXEL[img.encoding], data=img.data)
    if img.encoding == "png_depth_u16_mm":
        depth = decode_depth_m(img)
        return fm.RawImage(timestamp=ts, frame_id=frame_id, width=img.width, height=img.height,
                           encoding="32FC1", step=img.width * 4, data=depth.astype("<f4").tobytes())
    return fm.CompressedImage(timestamp=ts, frame_id=frame_id, data=img.data, format=img.encoding)


def calibration(frame: RgbdFrame) -> fm.CameraCalibration:
    k = frame.intrinsics
    return fm.CameraCalibration(
        timestamp=timestamp(frame.header.stamp_ns), frame_id=optical_frame(frame.camera),
        width=frame.rgb.width, height=frame.rgb.height, distortion_model="plumb_bob", D=[0.0] * 5,
        K=[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=[k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


def transform(pose: Pose, *, parent: str, child: str, stamp_ns: int) -> fm.FrameTransform:
    w, x, y, z = pose.q_wxyz
    return fm.FrameTransform(timestamp=timestamp(stamp_ns), parent_frame_id=parent, child_frame_id=child,
                             translation=fm.Vector3(x=pose.p[0], y=pose.p[1], z=pose.p[2]),
                             rotation=fm.Quaternion(x=x, y=y, z=z, w=w))


def camera_transforms(camera: str, T_world_camera: Pose, *, stamp_ns: int) -> fm.FrameTransforms:
    """``world`` → ``{camera}`` → ``{camera}_optical``: from a frame, or from the frame a grasp names."""
    return fm.FrameTransforms(transforms=_camera_chain(camera, T_world_camera, stamp_ns=stamp_ns))


def _camera_chain(camera: str, T_world_camera: Pose, *, stamp_ns: int) -> list[fm.FrameTransform]:
    optical = fm.FrameTransform(timestamp=timestamp(stamp_ns), parent_frame_id=camera,
                                child_frame_id=optical_frame(camera),
                                translation=fm.Vector3(x=0.0, y=0.0, z=0.0), rotation=_OPTICAL)
    return [transform(T_world_camera, parent=WORLD_FRAME, child=camera, stamp_ns=stamp_ns), optical]


def joint_states(state: ArmState) -> fm.JointStates:
    """Joints ``{arm}_joint1..7`` and both fingers at half the gripper width."""
    joints = [
        fm.JointState(name=f"{state.arm}_joint{i + 1}", position=q,
                      velocity=state.dq[i] if i < len(state.dq) else None)
        for i, q in enumerate(state.q)
    ]
    half = state.gripper_width_m / 2
    joints += [fm.JointState(name=f"{state.arm}_finger_joint{i}", position=half) for i in (1, 2)]
    return fm.JointStates(timestamp=timestamp(state.header.stamp_ns), joints=joints)


def gripper_transforms(state: ArmState) -> fm.FrameTransforms:
    return fm.FrameTransforms(transforms=[
        transform(state.T_world_ee, parent=WORLD_FRAME, child=f"{state.arm}_ee", stamp_ns=state.header.stamp_ns)])


def grasp_annotations(grasp: Grasp) -> fm.ImageAnnotations:
    """Picks' polygons, the grasp point (before and after depth refinement),
    its axis (green) and the fingers' closing line (blue), and a caption."""
    ts = timestamp(grasp.frame.header.stamp_ns)
    points = [
        fm.PointsAnnotation(timestamp=ts, type=fm.PointsAnnotationType.LineLoop,
                            points=[fm.Point2(x=u, y=v) for u, v in pick.polygon],
                            outline_color=_ROUND_COLOURS.get(pick.round, _YELLOW), thickness=2.0)
        for pick in grasp.picks if pick.polygon and not pick.skipped
    ]
    circles, caption = [], f"{grasp.oracle or 'oracle'}: {grasp.status}"
    if grasp.status == "ok":
        u, v = grasp.refined_pixel
        dx, dy = math.cos(grasp.angle_rad), math.sin(grasp.angle_rad)
        points += [_segment(u, v, dx, dy, AXIS_HALF_LENGTH_PX, ts, _GREEN),
                   _segment(u, v, -dy, dx, FINGER_HALF_LENGTH_PX, ts, _BLUE)]
        circles = [_circle(grasp.pixel, 8.0, ts, _YELLOW), _circle(grasp.refined_pixel, 12.0, ts, _RED)]
        depth = "no depth" if grasp.depth_m is None else f"depth {grasp.depth_m:.3f} m"
        caption += f", {depth}, {grasp.queries} queries" + (f", GUESS: {grasp.guess}" if grasp.guess else "")
    else:
        caption += f" ({grasp.error})"
    text = fm.TextAnnotation(timestamp=ts, position=fm.Point2(x=8.0, y=20.0), text=caption, font_size=14.0,
                             text_color=fm.Color(r=1, g=1, b=1, a=1), background_color=fm.Color(r=0, g=0, b=0, a=0.6))
    return fm.ImageAnnotations(timestamp=ts, circles=circles, points=points, texts=[text])


def grasp_frame(camera: str) -> str:
    return f"grasp_{camera}"


def _grasp_in_optical(grasp: Grasp) -> tuple[fm.Vector3, fm.Quaternion]:
    # A turn of angle_rad about the optical z axis takes x onto the image axis (cos a, sin a, 0).
    half = grasp.angle_rad / 2
    p = grasp.p_camera
    return fm.Vector3(x=p[0], y=p[1], z=p[2]), fm.Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def grasp_transforms(grasp: Grasp) -> fm.FrameTransforms:
    """The grasp as frame ``grasp_{camera}`` under the optical frame, with the
    camera's own transforms at the grasp's frame time (so the pose resolves
    even when no camera frame is shown)."""
    ref = grasp.frame
    stamp = ref.header.stamp_ns
    translation, rotation = _grasp_in_optical(grasp)
    target = fm.FrameTransform(timestamp=timestamp(stamp), parent_frame_id=optical_frame(ref.camera),
                               child_frame_id=grasp_frame(ref.camera), translation=translation, rotation=rotation)
    return fm.FrameTransforms(transforms=[*_camera_chain(ref.camera, ref.T_world_camera, stamp_ns=stamp), target])


def grasp_pose(grasp: Grasp) -> fm.PoseInFrame:
    """The grasp as a 3-D pose in the optical frame (an arrow along x in Foxglove's 3D panel)."""
    position, orientation = _grasp_in_optical(grasp)
    return fm.PoseInFrame(timestamp=timestamp(grasp.frame.header.stamp_ns), frame_id=optical_frame(grasp.frame.camera),
                          pose=fm.Pose(position=position, orientation=orientation))


def pick_log(result: PickResult) -> fm.Log:
    """A pick result as one log line: info when it succeeded, warning when it
    failed or was refused, error when the arm failed."""
    level = fm.LogLevel.Info if result.success else (
        fm.LogLevel.Error if result.status == "error" else fm.LogLevel.Warning)
    line = f"pick {result.status}"
    if result.object_name:
        line += f": {result.object_name}"
    if result.success or result.lift_height_m > 0:
        line += f", lifted {result.lift_height_m * 100:.1f} cm"
    if result.reason:
        line += f" ({result.reason})"
    if result.request_id:
        line += f" [request {result.request_id}]"
    return fm.Log(timestamp=timestamp(result.header.stamp_ns), level=level, message=line, name=result.arm)


def command_log(command: ArmCommand, *, arm: str) -> fm.Log:
    """A command sent to an arm, as one log line (who moved the arm, and why)."""
    words = [f"command {command.command}"]
    if command.command in ("reset", "auto"):
        words.append(f"object {command.object_name or 'random'}, seed {command.seed if command.seed >= 0 else 'next'}")
    if command.command == "auto":
        words.append(f"{command.count} picks")
    if command.command in ("pick", "auto"):
        words.append(f"camera {command.camera}")
    return fm.Log(timestamp=timestamp(command.header.stamp_ns), level=fm.LogLevel.Info,
                  message=", ".join(words), name=arm)


# JSON Schema of :func:`trajectory_plot`: one array per joint, for Foxglove's Plot panel.
TRAJECTORY_PLOT_SCHEMA = {
    "title": "oracle.TrajectoryPlot", "type": "object",
    "properties": {
        "arm": {"type": "string"}, "request_id": {"type": "string"},
        "segments": {"type": "array", "items": {"type": "string"}}, "duration_s": {"type": "number"},
        "t_s": {"type": "array", "items": {"type": "number"}},
        "gripper_width_m": {"type": "array", "items": {"type": "number"}},
        **{f"joint{i}": {"type": "array", "items": {"type": "number"}} for i in range(1, 8)},
    },
}


def trajectory_plot(plan: Trajectory) -> dict:
    """The planned trajectory as plain JSON: ``t_s`` and one array per joint
    (rad), e.g. ``/…/trajectory/plan.joint4[:]`` against ``.t_s[:]``."""
    out = {"arm": plan.arm, "request_id": plan.request_id, "segments": list(plan.segments),
           "duration_s": float(plan.duration_s), "t_s": np.asarray(plan.t_s, dtype=float).tolist(),
           "gripper_width_m": np.asarray(plan.gripper_width_m, dtype=float).tolist()}
    for i in range(plan.q.shape[1]):
        out[f"joint{i + 1}"] = np.asarray(plan.q[:, i], dtype=float).tolist()
    return out


def _segment(u: float, v: float, dx: float, dy: float, half: float, ts: fm.Timestamp, colour: fm.Color):
    return fm.PointsAnnotation(timestamp=ts, type=fm.PointsAnnotationType.LineList,
                               points=[fm.Point2(x=u - dx * half, y=v - dy * half),
                                       fm.Point2(x=u + dx * half, y=v + dy * half)],
                               outline_color=colour, thickness=3.0)


def _circle(pixel: tuple[float, float], diameter: float, ts: fm.Timestamp, colour: fm.Color):
    return fm.CircleAnnotation(timestamp=ts, position=fm.Point2(x=pixel[0], y=pixel[1]), diameter=diameter,
                               thickness=2.0, outline_color=colour, fill_color=fm.Color(r=0, g=0, b=0, a=0))

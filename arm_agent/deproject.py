"""From a Grasp on an image to a point and a yaw in the world.

Frames: ``Grasp.p_camera`` is OpenCV (x right, y down, z forward);
``FrameRef.T_world_camera`` is the MuJoCo camera (looks along −z, +x right,
+y up), so an OpenCV point (x, y, z) is (x, −y, −z) in the camera body.
The grasp angle is the principal axis of the region in the image (x right,
y down); the fingers close across it, so the closing yaw is the axis'
world yaw + π/2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arm_agent.errors import ArmError
from shared.messages import FrameRef, Grasp
from shared.projection import camera_to_world, pixel_to_camera

# p_world and p_camera of one grasp may disagree by rounding and by depth
# refinement done on a neighbouring pixel; more than this means the reasoner
# and the frame describe different points.
CONSISTENCY_TOL_M = 0.02
_AXIS_PROBE_PX = 20.0  # pixels along the axis used to carry it into the world


@dataclass(frozen=True, kw_only=True)
class GraspPoint:
    p_world: np.ndarray  # (3,) m
    yaw_rad: float  # world yaw of the fingers' closing direction
    axis_yaw_rad: float  # world yaw of the region's principal axis
    source: str  # "p_world", "p_camera" or "pixel"


class DeprojectionError(ArmError):
    """The grasp's depth or points are invalid or inconsistent with its frame."""


def _pixel_to_world(frame: FrameRef, u: float, v: float, depth_m: float) -> np.ndarray:
    return camera_to_world(pixel_to_camera(u, v, depth_m, frame.intrinsics), frame.T_world_camera)


def deproject(grasp: Grasp) -> GraspPoint:
    """The grasp point and closing yaw in the world; raises DeprojectionError.

    Uses ``p_world`` when the reasoner filled it, after checking it against
    ``p_camera`` and the frame pose; else ``p_camera``; else the refined pixel
    at ``depth_m``.
    """
    if grasp.depth_m is None:
        raise DeprojectionError("the grasp has no depth (depth_m null): the reasoner had no valid depth there")
    depth = float(grasp.depth_m)
    if not np.isfinite(depth) or depth <= 0.0:
        raise DeprojectionError(f"invalid depth {grasp.depth_m!r} m: expected a positive refined depth")
    frame = grasp.frame
    pixel = grasp.refined_pixel if any(grasp.refined_pixel) else grasp.pixel
    from_pixel = _pixel_to_world(frame, *pixel, depth)
    # Zeros stand for "none" in grasps recorded before null did.
    p_cam = np.asarray(grasp.p_camera if grasp.p_camera is not None else (0.0, 0.0, 0.0), dtype=float)
    from_camera = camera_to_world(p_cam, frame.T_world_camera) if np.any(p_cam) else None
    p_world = np.asarray(grasp.p_world if grasp.p_world is not None else (0.0, 0.0, 0.0), dtype=float)
    if not (np.all(np.isfinite(p_world)) and np.all(np.isfinite(p_cam))):
        raise DeprojectionError("non-finite grasp point")
    if np.any(p_world):
        reference = from_camera if from_camera is not None else from_pixel
        gap = float(np.linalg.norm(p_world - reference))
        if gap > CONSISTENCY_TOL_M:
            raise DeprojectionError(
                f"p_world {np.round(p_world, 3).tolist()} is {gap * 100:.1f} cm from the point the frame gives "
                f"{np.round(reference, 3).tolist()}: the grasp does not match its frame"
            )
        point, source = p_world, "p_world"
    elif from_camera is not None:
        point, source = from_camera, "p_camera"
    else:
        point, source = from_pixel, "pixel"
    axis_yaw = _axis_yaw(frame, pixel, depth, grasp.angle_rad)
    yaw = float(np.arctan2(np.sin(axis_yaw + np.pi / 2), np.cos(axis_yaw + np.pi / 2)))
    return GraspPoint(p_world=point, yaw_rad=yaw, axis_yaw_rad=axis_yaw, source=source)


def _axis_yaw(frame: FrameRef, pixel: tuple[float, float], depth: float, angle: float) -> float:
    # Carry the image axis into the world by deprojecting two pixels along it
    # at the grasp depth: right for tilted cameras and off-centre pixels alike.
    u, v = pixel
    du, dv = np.cos(angle) * _AXIS_PROBE_PX, np.sin(angle) * _AXIS_PROBE_PX
    a = _pixel_to_world(frame, u - du, v - dv, depth)
    b = _pixel_to_world(frame, u + du, v + dv, depth)
    d = b - a
    return float(np.arctan2(d[1], d[0]))

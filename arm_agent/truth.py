"""Grasps from the scene's ground truth, shaped as a reasoner would send them.

For tests and benchmarks of the arm alone: the object's grasp annotation is
projected into a camera of the world (pixel, image angle of its axis), the
depth is what that camera would read there (a ray from the camera to the
first surface), and the Grasp carries the frame it describes (intrinsics,
``T_world_camera`` in MuJoCo's camera convention, the sim time as stamp).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from arm_agent.world import sim_time_ns
from shared.messages import FrameRef, Grasp, Header, Pose
from shared.projection import Camera, intrinsics_from_fovy, wrap_half_turn

_AXIS_PROBE_M = 0.02


def camera_frame(model: mujoco.MjModel, data: mujoco.MjData, camera: str, *, stamp_ns: int) -> FrameRef:
    """The FrameRef of ``camera`` now: intrinsics from fovy and resolution (as the renderer's), pose from the sim."""
    cam = model.camera(camera)
    width, height = (int(v) for v in model.cam_resolution[cam.id])
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, data.cam_xmat[cam.id])
    return FrameRef(
        camera=camera, header=Header.now(stamp_ns=stamp_ns),
        intrinsics=intrinsics_from_fovy(float(model.cam_fovy[cam.id]), width=width, height=height),
        T_world_camera=Pose(p=tuple(float(v) for v in data.cam_xpos[cam.id]), q_wxyz=tuple(float(v) for v in quat)),
        width=width, height=height,
    )


def surface_hit(model: mujoco.MjModel, data: mujoco.MjData, camera: str, p_world: np.ndarray) -> np.ndarray:
    """Where the camera's ray through ``p_world`` first meets a surface (what depth reads)."""
    cam = model.camera(camera).id
    origin = data.cam_xpos[cam].copy()
    direction = np.asarray(p_world, dtype=float) - origin
    direction /= np.linalg.norm(direction)
    geom = np.array([-1], dtype=np.int32)
    dist = mujoco.mj_ray(model, data, origin, direction, None, True, -1, geom)
    if dist < 0:
        raise ValueError(f"camera {camera!r} sees no surface towards {np.round(p_world, 3).tolist()}")
    return origin + dist * direction


def annotated_grasp(model: mujoco.MjModel, data: mujoco.MjData, *, center_world: np.ndarray, axis_world: np.ndarray,
                    camera: str = "overhead", request_id: str = "", stamp_ns: int | None = None,
                    offset_world: np.ndarray | None = None) -> Grasp:
    """The Grasp a perfect reasoner sends for an annotation (world frame), optionally moved by ``offset_world``."""
    stamp = sim_time_ns(data) if stamp_ns is None else stamp_ns
    frame = camera_frame(model, data, camera, stamp_ns=stamp)
    center = np.asarray(center_world, dtype=float) + (0.0 if offset_world is None else np.asarray(offset_world))
    hit = surface_hit(model, data, camera, center)
    camera_model = Camera(frame)
    p_cam = camera_model.to_camera(hit)
    u, v = (float(c) for c in camera_model.project(p_cam))
    axis = np.asarray(axis_world, dtype=float)
    ua, va = camera_model.project(camera_model.to_camera(center + _AXIS_PROBE_M * axis))
    ub, vb = camera_model.project(camera_model.to_camera(center - _AXIS_PROBE_M * axis))
    angle = wrap_half_turn(math.atan2(va - vb, ua - ub))  # the axis has no direction: [−π/2, π/2)
    return Grasp(
        header=Header.now(stamp_ns=stamp), request_id=request_id, frame=frame, pixel=(u, v), refined_pixel=(u, v),
        angle_rad=angle, depth_m=float(p_cam[2]), p_camera=tuple(float(x) for x in p_cam),
        p_world=tuple(float(x) for x in hit), oracle="ground-truth",
    )


def object_extent(model: mujoco.MjModel, data: mujoco.MjData, body: str) -> np.ndarray:
    """World corners (N, 3) of the bounding boxes of ``body``'s geoms."""
    bid = model.body(body).id
    corners = []
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    for g in np.flatnonzero(model.geom_bodyid == bid):
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        R = data.geom_xmat[g].reshape(3, 3)
        corners.append((centre + signs * half) @ R.T + data.geom_xpos[g])
    return np.vstack(corners)


def off_object_point(model: mujoco.MjModel, data: mujoco.MjData, *, body: str, center_world: np.ndarray,
                     direction_world: np.ndarray, gap_m: float = 0.05) -> np.ndarray:
    """The point ``gap_m`` beyond the object's extent from ``center_world`` along ``direction_world`` (xy)."""
    d = np.array([direction_world[0], direction_world[1], 0.0])
    d /= np.linalg.norm(d)
    c = np.asarray(center_world, dtype=float)
    reach = float(np.max((object_extent(model, data, body) - c) @ d))
    return c + (reach + gap_m) * d

"""Pose and projection maths, shared by the method, the arm, the wire and
the ground truth: quaternion poses, the pinhole camera of a
:class:`~shared.messages.FrameRef`, pixel ↔ camera ↔ world.

Frames: ``FrameRef.T_world_camera`` follows MuJoCo (the camera looks along −z,
+x right, +y up); camera points (``p_camera``) are OpenCV's (x right, y down,
z forward); the image has u right, v down.

One principal point convention for every image of the house: pixel (u, v)
is (column, row) with integer coordinates at pixel centres, so that
``depth[round(v), round(u)]`` is the pixel a point falls in. MuJoCo's frustum
is symmetric about the image centre, which is then ``cx = (W − 1) / 2``,
``cy = (H − 1) / 2`` (:func:`intrinsics_from_fovy`); a frame from a real
camera carries its own calibrated ``cx, cy`` in the same convention.
"""

from __future__ import annotations

import math

import numpy as np

from shared.messages import FrameRef, Intrinsics, Pose


def wrap_half_turn(angle_rad: float) -> float:
    """An undirected axis angle folded into [−π/2, π/2) (an axis and its opposite are the same)."""
    wrapped = float((angle_rad + np.pi / 2) % np.pi - np.pi / 2)
    # Rounding can land exactly on +π/2, which the half-open range excludes.
    return -np.pi / 2 if wrapped >= np.pi / 2 else wrapped


def pose_matrix(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of a Pose: R (3, 3) from its unit quaternion (w, x, y, z), p (3,)."""
    w, x, y, z = np.asarray(pose.q_wxyz, dtype=float) / np.linalg.norm(pose.q_wxyz)
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    return R, np.asarray(pose.p, dtype=float)


def intrinsics_from_fovy(fovy_deg: float, *, width: int, height: int) -> Intrinsics:
    """Pinhole intrinsics of a MuJoCo camera: square pixels, ``fy = (H / 2) / tan(fovy / 2)``,
    principal point at the image centre in the pixel-centre convention above."""
    f = (height / 2.0) / math.tan(math.radians(fovy_deg) / 2.0)
    return Intrinsics(fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0)


# OpenCV camera axes (x right, y down, z forward) ↔ MuJoCo's (x right, y up, z backward);
# the flip is its own inverse.
CV_FROM_MJ = np.diag([1.0, -1.0, -1.0])


def pixel_to_camera(u: float, v: float, depth_m: float, intrinsics: Intrinsics) -> np.ndarray:
    """Pixel (u, v) at z-depth ``depth_m`` (m) → point (3,) in the OpenCV camera frame."""
    k = intrinsics
    return np.array([(u - k.cx) * depth_m / k.fx, (v - k.cy) * depth_m / k.fy, depth_m])


def camera_to_world(p_camera_cv, T_world_camera: Pose) -> np.ndarray:
    """An OpenCV-camera point (m) → the world, through a MuJoCo-convention camera pose."""
    R, p = pose_matrix(T_world_camera)
    return R @ (CV_FROM_MJ @ np.asarray(p_camera_cv, dtype=float)) + p


class Camera:
    """A FrameRef's pinhole camera, in OpenCV axes (x right, y down, z forward):
    the one world → pixel projection of the house (ground truth, the arm's
    truth grasps, eval)."""

    def __init__(self, frame: FrameRef) -> None:
        R_world_cam, p_world_cam = pose_matrix(frame.T_world_camera)
        self.R_cv_world = CV_FROM_MJ @ R_world_cam.T
        self.p_world_cam = p_world_cam
        k = frame.intrinsics
        self.f = np.array([k.fx, k.fy])
        self.c = np.array([k.cx, k.cy])

    def to_camera(self, p_world: np.ndarray) -> np.ndarray:
        """Points (N, 3) or (3,) in the world → OpenCV camera frame."""
        return (np.asarray(p_world) - self.p_world_cam) @ self.R_cv_world.T

    def project_axis(self, p_world: np.ndarray, axis_world: np.ndarray) -> tuple[float, float, float, float] | None:
        """(u, v, angle of the axis in the image, depth) of a point and a
        direction through it; None when the point is not in front of the camera."""
        x, y, z = self.to_camera(p_world)
        if z <= 1e-6:
            return None
        dx, dy, dz = axis_world @ self.R_cv_world.T
        # Differential of the projection: the image direction the axis takes at that point.
        du = self.f[0] * (dx * z - x * dz) / z**2
        dv = self.f[1] * (dy * z - y * dz) / z**2
        u, v = self.project(np.array([x, y, z]))
        return float(u), float(v), wrap_half_turn(np.arctan2(dv, du)), float(z)

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """Points (N, 3) or (3,) in the OpenCV camera frame, in front of it → pixels (N, 2) or (2,)."""
        p_cam = np.asarray(p_cam, dtype=float)
        return self.f * p_cam[..., :2] / p_cam[..., 2:3] + self.c

"""A lightweight cell for the pool's benchmark and tests: a synthetic camera and a grasp requester, no arm.

Each :class:`SyntheticWorkcell` (a workcell with no arm) is one camera name: before each request it puts
one frame of a drawn scene (an elongated part on a table, with metric depth)
and then asks for a grasp on it (``not_before`` = that frame's stamp), through
:meth:`~shared.clients.client.WorkcellClient.request_grasp`, which asks again when the
serving reasoner goes. Many cells share one process and one session: they
cost the bus and the reasoners what real cells cost (a frame and a request per
pick), and the machine almost nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np

from shared.clients.client import WorkcellClient
from shared.images import encode_depth, encode_rgb
from shared.messages import Grasp, Header, Intrinsics, Pose, RgbdFrame

TABLE_M, PART_M = 0.80, 0.74  # camera to table, camera to the part's top


def synthetic_frame(camera: str, *, seq: int, stamp_ns: int, size: tuple[int, int] = (320, 240)) -> RgbdFrame:
    """A drawn RGB-D frame: a dark bar on a grey table, seen from straight above."""
    width, height = size
    rgb = np.full((height, width, 3), 150, np.uint8)
    depth = np.full((height, width), TABLE_M, np.float32)
    centre, axes = (width // 2, height // 2), (width // 5, height // 14)
    cv2.ellipse(rgb, centre, axes, 20, 0, 360, (60, 40, 200), -1)
    cv2.ellipse(depth, centre, axes, 20, 0, 360, PART_M, -1)
    f = 0.9 * width
    return RgbdFrame(header=Header.now(seq=seq, stamp_ns=stamp_ns), camera=camera, world=camera,
                     rgb=encode_rgb(rgb, "rgb8"), depth=encode_depth(depth, "depth_f32_m"),
                     intrinsics=Intrinsics(fx=f, fy=f, cx=width / 2, cy=height / 2),
                     T_world_camera=Pose(p=(0.5, 0.0, 1.2), q_wxyz=(0.0, 1.0, 0.0, 0.0)))


@dataclass(frozen=True, kw_only=True)
class Answer:
    grasp: Grasp
    latency_s: float  # request put to grasp received


class SyntheticWorkcell:
    """One camera and its requester on the runtime ``rt`` (shared by many cells)."""

    def __init__(self, rt, *, camera: str, size: tuple[int, int] = (320, 240)) -> None:
        self.rt, self.camera, self.size = rt, camera, size
        self.client = WorkcellClient(rt, camera=camera, world=camera)
        self._seq = 0

    def ask(self, *, timeout_s: float = 120.0, request_id: str = "") -> Answer:
        """Put a fresh frame, ask for a grasp on it, wait for the one answer; raises StepTimeout."""
        self._seq += 1
        stamp_ns = time.time_ns()  # world time of this synthetic world: capture time
        self.rt.put(self.rt.keys.camera_rgbd(self.camera),
                    synthetic_frame(self.camera, seq=self._seq, stamp_ns=stamp_ns, size=self.size))
        start = time.monotonic()
        grasp = self.client.request_grasp(not_before_ns=stamp_ns, timeout_s=timeout_s, request_id=request_id)
        return Answer(grasp=grasp, latency_s=time.monotonic() - start)

"""A reasoner agent's bus counterpart for tests: a synthetic mug scene as an RgbdFrame, grasp requests, and
putting frames until the agent has one."""

from __future__ import annotations

import cv2
import numpy as np

from reasoner_agent.agent import ReasonerAgent
from shared import codec
from shared.images import encode_depth, encode_rgb
from shared.keys import Keys
from shared.messages import GraspRequest, Header, Intrinsics, Pose, RgbdFrame

KEYS = Keys()
HANDLE = (385.0, 250.0)  # the mug handle's pixel in scene()
# An overhead camera 1.2 m above (0.5, 0, 0): MuJoCo's camera looks along its −z;
# rotated 90° about z so that the image axes are not the world's.
OVERHEAD = Pose(p=(0.5, 0.0, 1.2), q_wxyz=(np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)))
INTR = Intrinsics(fx=600.0, fy=600.0, cx=320.0, cy=240.0)


def scene(width: int = 640, height: int = 480) -> tuple[np.ndarray, np.ndarray]:
    """A mug-like object on a table (table 0.80 m away, mug top 0.70 m)."""
    rng = np.random.default_rng(7)
    rgb = np.clip(rng.normal(150, 12, (height, width, 3)), 0, 255).astype(np.uint8)
    depth = np.full((height, width), 0.80, np.float32)
    s = width / 640.0
    centre, handle = (int(300 * s), int(250 * s)), (int(385 * s), int(250 * s))
    cv2.circle(rgb, centre, int(70 * s), (200, 60, 40), -1)
    cv2.circle(depth, centre, int(70 * s), 0.70, -1)
    cv2.ellipse(rgb, handle, (int(40 * s), int(22 * s)), 0, -90, 90, (180, 50, 30), max(1, int(12 * s)))
    cv2.ellipse(depth, handle, (int(40 * s), int(22 * s)), 0, -90, 90, 0.72, max(1, int(12 * s)))
    return rgb, depth


def frame_msg(*, camera: str = "overhead", seq: int = 1, stamp_ns: int = 1_000, size=(640, 480)) -> RgbdFrame:
    rgb, depth = scene(*size)
    scale = size[0] / 640.0
    intr = Intrinsics(fx=600.0 * scale, fy=600.0 * scale, cx=size[0] / 2, cy=size[1] / 2)
    return RgbdFrame(header=Header.now(seq=seq, stamp_ns=stamp_ns), camera=camera, world="cell",
                     rgb=encode_rgb(rgb, "rgb8"), depth=encode_depth(depth, "depth_f32_m"),
                     intrinsics=intr, T_world_camera=OVERHEAD)


def request_msg(request_id: str, *, camera: str = "overhead", not_before_ns: int = 0, **kw) -> GraspRequest:
    return GraspRequest(header=Header.now(), request_id=request_id, camera=camera, not_before_ns=not_before_ns, **kw)


def put(session, key: str, msg) -> None:
    session.put(key, codec.encode(msg), encoding=codec.zenoh_encoding(msg))


def deliver_frame(session, agent: ReasonerAgent, frame: RgbdFrame, *, tries: int = 50) -> None:
    """Put ``frame`` until the agent has it (its subscription may still be propagating)."""
    before = agent.frames.stats().received
    for _ in range(tries):
        put(session, KEYS.camera_rgbd(frame.camera), frame)
        if agent.frames.wait_received(before + 1, timeout_s=0.2):
            return
    raise TimeoutError("the agent never received a frame")

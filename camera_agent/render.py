"""RGB and metric depth of a MuJoCo scene from one of its cameras, on the CPU.

Conventions (checked against rendered scenes in tests/test_camera_render.py):

- Pixel (u, v) = (column, row), origin top-left, integer coordinates at pixel
  centres (OpenCV): the house's one convention, in which MuJoCo's symmetric
  frustum puts the principal point at ``cx = (W - 1) / 2``, ``cy = (H - 1) / 2``
  with ``fx = fy = (H / 2) / tan(fovy / 2)``
  (:func:`shared.projection.intrinsics_from_fovy`).
- Depth is z-depth in metres along the optical axis; pixels that see nothing
  (the far plane) are 0, like a depth sensor without a return.
- ``T_world_camera`` is the MuJoCo camera frame: +x right, +y up, looking
  along −z; ``p_world = p + R(q) · p_camera``.

Colour and depth come from two passes because MuJoCo's colour pass draws the
skybox and planes with depth offsets (0.4–0.8 mm here, metres at the sky);
the segmentation pass writes exact depth. Shadows and reflections are off by
default: they cost about 4× the render time here (bench/bench_camera.py).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: CPU rendering without a display

from dataclasses import dataclass

import mujoco
import numpy as np

from camera_agent.errors import SceneError
from shared.messages import MAX_IMAGE_SIDE, Intrinsics, Pose
from shared.projection import intrinsics_from_fovy
from shared.errors import ConfigError

# A pixel this close to the far plane saw nothing.
FAR_FRACTION = 0.999
DEFAULT_SIZE = (640, 480)


@dataclass(frozen=True, kw_only=True)
class RenderConfig:
    """Which camera and how: image size in pixels (None: the camera's ``resolution``
    in the scene, else 640x480), shadows and reflections on or off."""

    camera: str
    width: int | None = None
    height: int | None = None
    shadows: bool = False

    def __post_init__(self) -> None:
        if not self.camera:
            raise ConfigError("camera: expected a camera name of the scene, e.g. 'overhead'")
        if (self.width is None) != (self.height is None):
            raise ConfigError("size: give both width and height, or neither (the camera's resolution)")
        for name in ("width", "height"):
            value = getattr(self, name)
            if value is not None and not 0 < value <= MAX_IMAGE_SIDE:
                raise ConfigError(f"{name} {value}: expected 1..{MAX_IMAGE_SIDE} pixels")


@dataclass(frozen=True, kw_only=True)
class RenderedView:
    """One rendered view: ``rgb`` (H, W, 3) uint8, ``depth_m`` (H, W) float32."""

    rgb: np.ndarray
    depth_m: np.ndarray
    intrinsics: Intrinsics
    T_world_camera: Pose


def load_model(mjcf: str, *, assets: dict[str, bytes] | None = None, path: str | None = None,
               width: int = 0, height: int = 0) -> mujoco.MjModel:
    """Compile a scene from an MJCF string (with its assets) or a file ``path``.

    The offscreen buffer is grown to ``width`` x ``height`` if given (a
    :class:`SceneRenderer` grows it to its image size anyway). Raises
    SceneError with MuJoCo's message when the scene does not compile.
    """
    try:
        if path is not None:
            model = mujoco.MjModel.from_xml_path(path)
        else:
            model = mujoco.MjModel.from_xml_string(mjcf, assets or {})
    except ValueError as exc:
        raise SceneError(f"the scene {path or '(from the bus)'} does not compile: {exc}") from exc
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    return model


def camera_names(model: mujoco.MjModel) -> list[str]:
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) or f"#{i}" for i in range(model.ncam)]


def image_size(model: mujoco.MjModel, camera_id: int, config: RenderConfig) -> tuple[int, int]:
    """(width, height): the configured size, else the camera's resolution if it has one, else 640x480."""
    if config.width is not None and config.height is not None:
        return config.width, config.height
    width, height = (int(v) for v in model.cam_resolution[camera_id])
    if width > 1 and height > 1:  # MuJoCo's default resolution is 1x1: "not set"
        return width, height
    return DEFAULT_SIZE


def camera_pose(data: mujoco.MjData, camera_id: int) -> Pose:
    """T_world_camera of a camera at the current kinematics of ``data``."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, data.cam_xmat[camera_id])
    q /= np.linalg.norm(q)
    return Pose(p=tuple(float(x) for x in data.cam_xpos[camera_id]), q_wxyz=tuple(float(x) for x in q))


class SceneRenderer:
    """Renders one camera of one compiled model; a context manager (frees the GL context).

    Not thread-safe: the GL context is current on the thread that renders.
    """

    def __init__(self, model: mujoco.MjModel, config: RenderConfig) -> None:
        self._con = None
        self.model = model
        self.config = config
        self.camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, config.camera)
        if self.camera_id < 0:
            raise SceneError(f"the scene has no camera {config.camera!r}; its cameras: {camera_names(model)}")
        if model.cam_sensorsize[self.camera_id].any():
            raise SceneError(f"camera {config.camera!r} sets sensorsize/focal; give it a fovy instead")
        self.width, self.height = image_size(model, self.camera_id, config)
        self.data = mujoco.MjData(model)
        self.intrinsics = intrinsics_from_fovy(float(model.cam_fovy[self.camera_id]),
                                               width=self.width, height=self.height)
        self._open_gl()

    def _open_gl(self) -> None:
        w, h = self.width, self.height
        # The offscreen buffer must hold the image; scenes often leave it at 640x480.
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, w)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, h)
        self._gl = mujoco.GLContext(w, h)
        self._gl.make_current()
        self._con = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(self.model, maxgeom=10000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.config.shadows
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.config.shadows
        self._option = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = self.camera_id
        self._rect = mujoco.MjrRect(0, 0, w, h)
        self._rgb = np.empty((h, w, 3), np.uint8)
        self._zbuf = np.empty((h, w), np.float32)
        extent = self.model.stat.extent
        near = np.float32(self.model.vis.map.znear * extent)
        self._far = np.float32(self.model.vis.map.zfar * extent)
        # Undo the reversed-z perspective mapping (as mujoco.Renderer does), in float32.
        c = -(self._far + near) / (self._far - near)
        d = -(np.float32(2) * self._far * near) / (self._far - near)
        self._c = np.float32(-0.5) * c - np.float32(0.5)
        self._d = np.float32(-0.5) * d

    def set_state(self, qpos: np.ndarray) -> None:
        """Put the scene in the configuration ``qpos`` (model.nq values)."""
        if qpos.shape != (self.model.nq,):
            raise ValueError(f"qpos: expected {self.model.nq} values for this scene, got shape {qpos.shape}")
        self.data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self.data)

    def render(self) -> RenderedView:
        """Render colour and depth of the current state (see :meth:`set_state`)."""
        if self._con is None:
            raise RuntimeError("render after close")
        self._gl.make_current()
        mujoco.mjv_updateScene(self.model, self.data, self._option, None, self._cam,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self._scene)
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        rgb = np.flipud(self._rgb).copy()  # OpenGL rows start at the bottom
        flags = self._scene.flags
        saved = (flags[mujoco.mjtRndFlag.mjRND_SEGMENT], flags[mujoco.mjtRndFlag.mjRND_IDCOLOR])
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            mujoco.mjr_render(self._rect, self._scene, self._con)
            mujoco.mjr_readPixels(None, self._zbuf, self._rect, self._con)
        finally:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT], flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = saved
        depth = np.flipud(self._d / (self._zbuf + self._c))
        depth = np.where(depth >= self._far * FAR_FRACTION, np.float32(0), depth).astype(np.float32)
        return RenderedView(rgb=rgb, depth_m=depth, intrinsics=self.intrinsics,
                            T_world_camera=camera_pose(self.data, self.camera_id))

    def close(self) -> None:
        if self._con is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
            self._gl.free()

    def __enter__(self) -> "SceneRenderer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

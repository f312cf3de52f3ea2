"""Scenes of the cell: drawn from a seed, built into a MuJoCo spec.

Frames: the world origin is the robot base (``link0``), z up, x towards the
table's far side; the table top is the plane z = :data:`TABLE_TOP_Z`. The
object's body is :data:`OBJECT_BODY` (a free joint, :data:`OBJECT_JOINT`).

A scene is drawn from a seed (:func:`draw_scene`): which object, where on the
table (every grasp annotation lands in the top-down reach box of
:class:`WorldConfig`, and the whole object lies inside the overhead camera's
view), its yaw and its colours. The same seed gives the same scene.
:func:`build_spec` makes the cell's spec for it: robot, table, lights,
cameras, object.

Cameras (MuJoCo convention: look along −z, +x right, +y up):

- ``overhead``: fixed above the table, looking straight down, the robot at the
  bottom of the image; it sees the whole area objects are placed in.
- ``hand``: on the hand, looking along the approach direction (the hand's +z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from arm_agent import franka
from arm_agent.objects import LIBRARY, SceneObject, get_object, jitter_palette
from arm_agent.room import SCENES, add_textured_table, seeded_lights
from shared.errors import ConfigError

TABLE_TOP_Z = 0.0
OBJECT_BODY = "object"
OBJECT_JOINT = "object_free"
CAMERAS = ("overhead", "hand")
_MAX_PLACEMENT_TRIES = 200
_SPAWN_GAP_M = 0.001  # objects start this far above the table and settle onto it


@dataclass(frozen=True, kw_only=True)
class WorldConfig:
    """How the cell is built. Lengths in metres, angles in degrees where ``_deg``."""

    timestep_s: float = 0.002
    robot_mjcf: str | None = None  # a mesh model with the same names; None = the bundled one
    reach_x_m: tuple[float, float] = (0.35, 0.65)  # where grasp centres may land, in front of the base
    reach_y_m: tuple[float, float] = (-0.2, 0.2)
    colour_jitter: float = 0.08
    settle_s: float = 0.5  # simulated time a reset lets the object come to rest
    overhead_size: tuple[int, int] = (640, 480)
    overhead_height_m: float = 1.0  # above the table, over the centre of the reach box
    overhead_fovy_deg: float = 30.0
    hand_fovy_deg: float = 55.0
    offscreen_size: tuple[int, int] = (1280, 960)
    view_margin_m: float = 0.02  # the whole object stays this far inside the overhead image's edges
    room: str = "plain"  # or "textured": a wood or cloth table, lighting drawn from the seed (arm_agent.room)

    def __post_init__(self) -> None:
        if not 0.0005 <= self.timestep_s <= 0.004:
            raise ConfigError(f"timestep_s: expected 0.0005..0.004 s for stable grasps, got {self.timestep_s}")
        for name in ("reach_x_m", "reach_y_m"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ConfigError(f"{name}: expected (low, high) with low < high, got {(lo, hi)}")
        if self.reach_x_m[0] < 0.2 or self.reach_x_m[1] > 0.8:
            raise ConfigError(f"reach_x_m: expected within 0.2..0.8 m of the base (top-down reach), got {self.reach_x_m}")
        if self.robot_mjcf is not None:
            robot_mjcf_path(self.robot_mjcf, option="robot_mjcf")
        if not 0.0 <= self.colour_jitter <= 0.3:
            raise ConfigError(f"colour_jitter: expected 0..0.3, got {self.colour_jitter}")
        if self.view_margin_m < 0.0:
            raise ConfigError(f"view_margin_m: expected >= 0 m, got {self.view_margin_m}")
        if self.room not in SCENES:
            raise ConfigError(f"--scene {self.room!r}: expected one of {', '.join(SCENES)}")
        if self.settle_s < 0.0:
            raise ConfigError(f"settle_s: expected >= 0, got {self.settle_s}")
        if not 1.0 <= self.overhead_fovy_deg <= 120.0 or not 1.0 <= self.hand_fovy_deg <= 120.0:
            raise ConfigError("overhead_fovy_deg, hand_fovy_deg: expected 1..120 degrees")
        ow, oh = self.offscreen_size
        if ow < self.overhead_size[0] or oh < self.overhead_size[1]:
            raise ConfigError(f"offscreen_size {self.offscreen_size} must hold overhead_size {self.overhead_size}")

    @property
    def reach_centre_xy(self) -> tuple[float, float]:
        """The middle of the reach box (m): the overhead camera is above it."""
        return sum(self.reach_x_m) / 2, sum(self.reach_y_m) / 2


def robot_mjcf_path(value: str, *, option: str = "--robot-mjcf") -> str:
    """A robot model's path checked to be a file; raises ConfigError naming ``option`` and what the model needs."""
    if not Path(value).is_file():
        raise ConfigError(f"{option} {value}: no such file; give the path of a Panda MJCF with the joints "
                          "joint1..joint7, finger_joint1, finger_joint2 and a body 'hand'")
    return value


@dataclass(frozen=True, kw_only=True)
class Scene:
    """One drawn scene: the object and its pose on the table (x, y in m, yaw in rad)."""

    seed: int
    object_name: str
    x: float
    y: float
    yaw: float
    palette: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)


def draw_scene(seed: int, *, config: WorldConfig, object_name: str | None = None) -> Scene:
    """The scene of ``seed``: a random object (or ``object_name``) placed so that
    every grasp annotation is inside the reach box and the whole object inside
    the overhead view. Raises ConfigError for an unknown object or one that
    cannot be placed."""
    rng = np.random.default_rng(seed)
    names = list(LIBRARY)
    name = names[int(rng.integers(len(names)))] if object_name is None else object_name
    spec = get_object(name)
    # Without annotations (a user's file) the object's centre must be in reach instead.
    grasps_xy = np.array([g.center[:2] for g in spec.grasps] or [(0.0, 0.0)])
    footprint = spec.footprint_xy()
    reach, view = (config.reach_x_m, config.reach_y_m), overhead_view_box(config)
    for _ in range(_MAX_PLACEMENT_TRIES):
        x, y = rng.uniform(*config.reach_x_m), rng.uniform(*config.reach_y_m)
        yaw = float(rng.uniform(-math.pi, math.pi))
        if _inside(_to_world_xy(grasps_xy, x, y, yaw), reach) and _inside(_to_world_xy(footprint, x, y, yaw), view):
            palette = jitter_palette(spec.palette, rng, amount=config.colour_jitter)
            return Scene(seed=seed, object_name=name, x=float(x), y=float(y), yaw=yaw, palette=palette)
    raise ConfigError(f"object {name!r} cannot be placed with all grasps inside x {config.reach_x_m}, "
                      f"y {config.reach_y_m} and the whole object in the overhead view; widen the reach box "
                      "or raise the overhead camera")


def overhead_view_box(config: WorldConfig) -> tuple[tuple[float, float], tuple[float, float]]:
    """The table area (x, y ranges, m) the overhead image shows, less ``view_margin_m``.

    Image up is world +x (the vertical field of view), image right world −y.
    """
    half_x = config.overhead_height_m * math.tan(math.radians(config.overhead_fovy_deg) / 2)
    half_y = half_x * config.overhead_size[0] / config.overhead_size[1]
    cx, cy = config.reach_centre_xy
    mx, my = half_x - config.view_margin_m, half_y - config.view_margin_m
    return (cx - mx, cx + mx), (cy - my, cy + my)


def _to_world_xy(points: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return points @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _inside(points: np.ndarray, box: tuple[tuple[float, float], tuple[float, float]]) -> bool:
    (x0, x1), (y0, y1) = box
    return bool(np.all((points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)))


def build_spec(scene: Scene, *, config: WorldConfig) -> mujoco.MjSpec:
    """The cell's spec for ``scene``: robot, table, lights, cameras and the object."""
    spec = franka.load_robot_spec(config.robot_mjcf) if config.robot_mjcf else franka.franka_spec()
    spec.modelname = "oracle_grasp_cell"
    _set_options(spec, config)
    _add_room(spec, textured_seed=scene.seed if config.room == "textured" else None)
    _add_cameras(spec, config)
    _add_object(spec, get_object(scene.object_name), scene)
    return spec


def _set_options(spec: mujoco.MjSpec, config: WorldConfig) -> None:
    spec.option.timestep = config.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.visual.global_.offwidth, spec.visual.global_.offheight = config.offscreen_size
    # Headlight, key and fill add up to ~1 on a surface facing up: colours do not wash out.
    spec.visual.headlight.ambient = [0.2, 0.2, 0.2]
    spec.visual.headlight.diffuse = [0.1, 0.1, 0.1]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]


# A blue-grey laminate worktop: steel, black, white, wood, cardboard and the
# warm colours all stand out from it by hue or lightness (a mid-grey top hid
# the steel objects, a wooden one the cardboard box and wooden handles).
TABLE_RGBA = (0.45, 0.55, 0.63, 1.0)
FLOOR_RGBA = (0.32, 0.33, 0.36, 1.0)
LEG_RGBA = (0.30, 0.30, 0.32, 1.0)


def _add_room(spec: mujoco.MjSpec, *, textured_seed: int | None = None) -> None:
    """Floor, table and lights; with ``textured_seed`` the table is wood or cloth and the lights are drawn from it."""
    world = spec.worldbody
    floor_z = TABLE_TOP_Z - 0.75
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05], pos=[0, 0, floor_z],
                   rgba=list(FLOOR_RGBA))
    table = world.add_body(name="table", pos=[0.35, 0.0, TABLE_TOP_Z])
    top = table.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.6, 0.02], pos=[0, 0, -0.02],
                         rgba=list(TABLE_RGBA), friction=[0.8, 0.01, 0.0001])
    if textured_seed is not None:
        add_textured_table(spec, top, seed=textured_seed)
    for sx in (-1, 1):
        for sy in (-1, 1):
            # Legs are scenery: nothing rests against them.
            table.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025, 0.025, 0.365],
                           pos=[sx * 0.55, sy * 0.55, -0.04 - 0.365], rgba=list(LEG_RGBA),
                           contype=0, conaffinity=0, group=1)
    # A key light from above and in front (the shading that shows an object's
    # shape from the overhead camera) and a dim fill from the side.
    lights = [([0.9, -0.3, 2.0], 0.6, [1.0] * 3), ([-0.5, 1.0, 2.5], 0.2, [1.0] * 3)]
    for pos, diffuse, colour in (seeded_lights(textured_seed) if textured_seed is not None else lights):
        direction = -np.asarray(pos) + np.array([0.5, 0.0, 0.0])
        world.add_light(pos=pos, dir=list(direction / np.linalg.norm(direction)), castshadow=False,
                        diffuse=[diffuse * c for c in colour], specular=[0.15, 0.15, 0.15],
                        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)


def _add_cameras(spec: mujoco.MjSpec, config: WorldConfig) -> None:
    cx, cy = config.reach_centre_xy
    # Image right = world −y, image up = world +x: the robot is at the bottom of the image.
    spec.worldbody.add_camera(name="overhead", pos=[cx, cy, TABLE_TOP_Z + config.overhead_height_m],
                              quat=_quat_from_axes((0, -1, 0), (1, 0, 0)), fovy=config.overhead_fovy_deg,
                              resolution=list(config.overhead_size))
    # Camera −z = hand +z (the approach direction); image up = hand +x.
    spec.body(franka.HAND_BODY).add_camera(name="hand", pos=[0.065, 0.0, 0.035], quat=_quat_from_axes((0, 1, 0), (1, 0, 0)),
                                           fovy=config.hand_fovy_deg, resolution=list(config.overhead_size))


def _quat_from_axes(x_axis, y_axis) -> list[float]:
    """The quaternion (w, x, y, z) of the frame whose x and y axes are given (z = x × y)."""
    x, y = np.asarray(x_axis, dtype=float), np.asarray(y_axis, dtype=float)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, np.cross(x, y)]).ravel())
    return quat.tolist()


def _add_object(spec: mujoco.MjSpec, obj: SceneObject, scene: Scene) -> None:
    half = scene.yaw / 2
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=[scene.x, scene.y, TABLE_TOP_Z + _SPAWN_GAP_M],
                                   quat=[math.cos(half), 0.0, 0.0, math.sin(half)])
    body.add_freejoint(name=OBJECT_JOINT)
    obj.build(body, scene.palette)
    if obj.assets:  # an object from files brings its meshes and textures
        spec.assets = {**spec.assets, **obj.assets}

"""The simulated cell: the Franka on a table, one object of the library, cameras.

Frames: the world origin is the robot base (``link0``), z up, x towards the
table's far side; the table top is the plane z = :data:`TABLE_TOP_Z`. The
object's body is ``object`` (a free joint); its qpos follows the robot's 9.

A scene is drawn from a seed: which object, where on the table (every grasp
annotation lands in the top-down reach box of :class:`WorldConfig`), its yaw
and its colours. The same seed gives the same scene; each new scene gets a
new ``model_id``, so a remote renderer knows to fetch the model again.

API: :class:`World` (``model``, ``data``, ``scene``, ``model_id``,
``reset(seed=, object_name=, arm_q=)``, ``set_arm(q, gripper_width_m=)``,
``step(n)``, ``time_s``/``time_ns``, ``qpos``, ``object_pose()``,
``annotations_world()``, ``to_sim_model(world)``, ``to_sim_state(world)``);
:func:`draw_scene` and :func:`build_spec` for the pieces; :func:`load_world_mjcf`
compiles an exported cell (what a remote renderer does).

Cameras (MuJoCo convention: look along −z, +x right, +y up):

- ``overhead``: fixed above the table, looking straight down, the robot at the
  bottom of the image; it sees the whole area objects are placed in.
- ``hand``: on the hand, looking along the approach direction (the hand's +z).
"""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from arm_agent import franka
from arm_agent.objects import LIBRARY, ObjectSpec, get_object, jitter_palette
from shared.errors import ConfigError
from shared.messages import GraspAnnotation, Header, Pose, SimModel, SimState

TABLE_TOP_Z = 0.0
OBJECT_BODY = "object"
OBJECT_JOINT = "object_free"
CAMERAS = ("overhead", "hand")
# The arm folded back over its base, out of the overhead camera's view.
OBSERVE_Q = np.array([0.0, -1.2, 0.0, -2.9, 0.0, 1.9, 0.785])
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

    def __post_init__(self) -> None:
        if not 0.0005 <= self.timestep_s <= 0.004:
            raise ConfigError(f"timestep_s: expected 0.0005..0.004 s for stable grasps, got {self.timestep_s}")
        for name in ("reach_x_m", "reach_y_m"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ConfigError(f"{name}: expected (low, high) with low < high, got {(lo, hi)}")
        if self.reach_x_m[0] < 0.2 or self.reach_x_m[1] > 0.8:
            raise ConfigError(f"reach_x_m: expected within 0.2..0.8 m of the base (top-down reach), got {self.reach_x_m}")
        if self.robot_mjcf is not None and not Path(self.robot_mjcf).is_file():
            raise ConfigError(f"robot_mjcf {self.robot_mjcf}: no such file; give the path of a Panda MJCF "
                              "with the joints joint1..joint7, finger_joint1, finger_joint2 and a body 'hand'")
        if not 0.0 <= self.colour_jitter <= 0.3:
            raise ConfigError(f"colour_jitter: expected 0..0.3, got {self.colour_jitter}")
        if self.settle_s < 0.0:
            raise ConfigError(f"settle_s: expected >= 0, got {self.settle_s}")
        if not 1.0 <= self.overhead_fovy_deg <= 120.0 or not 1.0 <= self.hand_fovy_deg <= 120.0:
            raise ConfigError("overhead_fovy_deg, hand_fovy_deg: expected 1..120 degrees")
        ow, oh = self.offscreen_size
        if ow < self.overhead_size[0] or oh < self.overhead_size[1]:
            raise ConfigError(f"offscreen_size {self.offscreen_size} must hold overhead_size {self.overhead_size}")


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
    every grasp annotation is inside the reach box. Raises ConfigError for an
    unknown object or one that cannot be placed."""
    rng = np.random.default_rng(seed)
    names = list(LIBRARY)
    name = names[int(rng.integers(len(names)))] if object_name is None else object_name
    spec = get_object(name)
    for _ in range(_MAX_PLACEMENT_TRIES):
        x, y = rng.uniform(*config.reach_x_m), rng.uniform(*config.reach_y_m)
        yaw = float(rng.uniform(-math.pi, math.pi))
        if all(_in_reach(_to_world_xy(g.center, x, y, yaw), config) for g in spec.grasps):
            palette = jitter_palette(spec.palette, rng, amount=config.colour_jitter)
            return Scene(seed=seed, object_name=name, x=float(x), y=float(y), yaw=yaw, palette=palette)
    raise ConfigError(f"object {name!r} cannot be placed with all grasps inside x {config.reach_x_m}, "
                      f"y {config.reach_y_m}; widen the reach box")


def _to_world_xy(p, x: float, y: float, yaw: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return (x + c * p[0] - s * p[1], y + s * p[0] + c * p[1])


def _in_reach(xy: tuple[float, float], config: WorldConfig) -> bool:
    return config.reach_x_m[0] <= xy[0] <= config.reach_x_m[1] and config.reach_y_m[0] <= xy[1] <= config.reach_y_m[1]


def build_spec(scene: Scene, *, config: WorldConfig) -> mujoco.MjSpec:
    """The cell's spec for ``scene``: robot, table, lights, cameras and the object."""
    spec = franka.load_robot_spec(config.robot_mjcf) if config.robot_mjcf else franka.franka_spec()
    spec.modelname = "oracle_grasp_cell"
    _set_options(spec, config)
    _add_room(spec)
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


def _add_room(spec: mujoco.MjSpec) -> None:
    world = spec.worldbody
    floor_z = TABLE_TOP_Z - 0.75
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05], pos=[0, 0, floor_z],
                   rgba=[0.55, 0.55, 0.57, 1])
    table = world.add_body(name="table", pos=[0.35, 0.0, TABLE_TOP_Z])
    table.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.6, 0.02], pos=[0, 0, -0.02],
                   rgba=[0.55, 0.58, 0.60, 1], friction=[0.8, 0.01, 0.0001])
    for sx in (-1, 1):
        for sy in (-1, 1):
            # Legs are scenery: nothing rests against them.
            table.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025, 0.025, 0.365],
                           pos=[sx * 0.55, sy * 0.55, -0.04 - 0.365], rgba=[0.45, 0.45, 0.47, 1],
                           contype=0, conaffinity=0, group=1)
    for pos, diffuse in (([0.5, 0.0, 2.0], 0.5), ([-0.5, 1.0, 2.5], 0.15)):
        direction = -np.asarray(pos) + np.array([0.5, 0.0, 0.0])
        world.add_light(pos=pos, dir=list(direction / np.linalg.norm(direction)), castshadow=False,
                        diffuse=[diffuse] * 3, specular=[0.1, 0.1, 0.1],
                        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)


def _add_cameras(spec: mujoco.MjSpec, config: WorldConfig) -> None:
    cx = sum(config.reach_x_m) / 2
    cy = sum(config.reach_y_m) / 2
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


def _add_object(spec: mujoco.MjSpec, obj: ObjectSpec, scene: Scene) -> None:
    half = scene.yaw / 2
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=[scene.x, scene.y, TABLE_TOP_Z + _SPAWN_GAP_M],
                                   quat=[math.cos(half), 0.0, 0.0, math.sin(half)])
    body.add_freejoint(name=OBJECT_JOINT)
    obj.build(body, scene.palette)


def annotation_to_world(grasp: GraspAnnotation, pose: Pose) -> GraspAnnotation:
    """``grasp`` (object frame) expressed in the world, given the object's pose."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(pose.q_wxyz, dtype=float))
    R = R.reshape(3, 3)
    center = R @ np.asarray(grasp.center) + np.asarray(pose.p)
    axis = R @ np.asarray(grasp.axis)
    return GraspAnnotation(center=tuple(float(v) for v in center), axis=tuple(float(v) for v in axis),
                           width_m=grasp.width_m, label=grasp.label)


class World:
    """The cell's MuJoCo model and data for the current scene.

    ``reset`` builds a new model (the object changes), so ids looked up in
    ``model`` are valid until the next reset. Only one thread should step it.
    """

    def __init__(self, config: WorldConfig | None = None, *, seed: int = 0, object_name: str | None = None) -> None:
        self.config = config or WorldConfig()
        self._next_seed = seed
        self.model_id = ""
        self.reset(seed=seed, object_name=object_name)

    def reset(self, *, seed: int | None = None, object_name: str | None = None,
              arm_q: np.ndarray | None = None) -> Scene:
        """A new scene from ``seed`` (None = the next seed), arm at ``arm_q``
        (default :data:`OBSERVE_Q`), gripper open, settled for ``settle_s``."""
        seed = self._next_seed if seed is None else int(seed)
        self._next_seed = seed + 1
        self.scene = draw_scene(seed, config=self.config, object_name=object_name)
        self._spec = build_spec(self.scene, config=self.config)
        self.model = self._spec.compile()
        # World time runs on across scenes: frames and requests compare stamps
        # with it, so a new scene must never start earlier than the old one ended.
        t_prev = self.data.time if getattr(self, "data", None) is not None else 0.0
        self.data = mujoco.MjData(self.model)
        self.data.time = t_prev
        self.model_id = f"{self.scene.object_name.replace(' ', '_')}-{seed}-{uuid.uuid4().hex[:8]}"
        self.object_spec = get_object(self.scene.object_name)
        self._object_qpos = int(self.model.joint(OBJECT_JOINT).qposadr[0])
        self.set_arm(OBSERVE_Q if arm_q is None else arm_q, gripper_width_m=franka.GRIPPER_MAX_WIDTH_M)
        self.step(int(round(self.config.settle_s / self.model.opt.timestep)))
        return self.scene

    def set_arm(self, q: np.ndarray, *, gripper_width_m: float) -> None:
        """Put the arm at ``q`` (rad, 7) at rest with the servos holding it there."""
        for i, name in enumerate(franka.ARM_JOINTS):
            joint = self.model.joint(name)
            self.data.qpos[joint.qposadr[0]] = q[i]
            self.data.qvel[joint.dofadr[0]] = 0.0
            self.data.ctrl[self.model.actuator(franka.ARM_ACTUATORS[i]).id] = q[i]
        for name in franka.FINGER_JOINTS:
            self.data.qpos[self.model.joint(name).qposadr[0]] = gripper_width_m / 2
        self.data.ctrl[self.model.actuator(franka.GRIPPER_ACTUATOR).id] = gripper_width_m
        mujoco.mj_forward(self.model, self.data)

    def step(self, n: int = 1) -> None:
        """Advance the simulation ``n`` timesteps."""
        if n > 0:
            mujoco.mj_step(self.model, self.data, n)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def time_ns(self) -> int:
        return int(round(self.data.time * 1e9))

    @property
    def qpos(self) -> np.ndarray:
        return self.data.qpos.copy()

    def object_pose(self) -> Pose:
        """The object's body pose in the world, from its free joint (current after every step)."""
        q = self.data.qpos[self._object_qpos:self._object_qpos + 7]
        return Pose(p=tuple(float(v) for v in q[:3]), q_wxyz=tuple(float(v) for v in q[3:] / np.linalg.norm(q[3:])))

    def annotations_world(self) -> list[GraspAnnotation]:
        """The object's grasp annotations at its current pose, primary first."""
        pose = self.object_pose()
        return [annotation_to_world(g, pose) for g in self.object_spec.grasps]

    def to_sim_model(self, world_name: str, *, header: Header | None = None) -> SimModel:
        """What a remote renderer needs: the MJCF (self-contained, assets inline), cameras, object."""
        cameras = [self.model.camera(i).name for i in range(self.model.ncam)]
        assets = {k: bytes(v) for k, v in self._spec.assets.items()}
        return SimModel(header=header or Header.now(stamp_ns=self.time_ns), world=world_name,
                        model_id=self.model_id, mjcf=self._spec.to_xml(), assets=assets, cameras=cameras,
                        object_name=self.scene.object_name, object_body=OBJECT_BODY,
                        annotations=list(self.object_spec.grasps), library=list(LIBRARY))

    def to_sim_state(self, world_name: str, *, seq: int = 0, with_qvel: bool = False) -> SimState:
        """The state a renderer replays: sim time and qpos (and qvel if asked)."""
        return SimState(header=Header.now(seq=seq, stamp_ns=self.time_ns), world=world_name,
                        model_id=self.model_id, qpos=self.qpos, qvel=self.data.qvel.copy() if with_qvel else None)


def load_world_mjcf(mjcf: str, assets: dict[str, bytes] | None = None) -> mujoco.MjModel:
    """Compile an exported cell (:meth:`World.to_sim_model`); raises ConfigError if it does not compile."""
    try:
        return mujoco.MjModel.from_xml_string(mjcf, assets or {})
    except ValueError as exc:
        raise ConfigError(f"the cell's MJCF does not compile: {exc}") from exc



def robot_mjcf_path(value: str) -> str:
    """A ``--robot-mjcf`` value checked to be a file; raises ConfigError saying what is needed."""
    if not Path(value).is_file():
        raise ConfigError(f"--robot-mjcf {value}: no such file; give the path of a Panda MJCF with the joints "
                          "joint1..joint7, finger_joint1, finger_joint2 and a body 'hand'")
    return value

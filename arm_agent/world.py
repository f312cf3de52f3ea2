"""The simulated cell: the Franka on a table, one object of the library, cameras.

:class:`World` holds the MuJoCo model and data of the current scene (drawn
and built by :mod:`arm_agent.scene`, where the scene's names live); the
object's qpos follows the robot's 9. Each new scene gets a new ``model_id``,
so a remote renderer knows to fetch the model again, and world time runs on
across scenes.

API: :class:`World` (``model``, ``data``, ``scene``, ``model_id``,
``reset(seed=, object_name=, arm_q=)``, ``set_arm(q, gripper_width_m=)``,
``step(n)``, ``time_ns``, ``qpos``, ``object_pose()``,
``annotations_world()``, ``to_sim_model(world)``, ``to_sim_state(world)``);
:func:`load_world_mjcf` compiles an exported cell (what a remote renderer does).
"""

from __future__ import annotations

import re
import uuid
from pathlib import Path

import mujoco
import numpy as np

from arm_agent import franka
from arm_agent.objects import get_object, reset_names
from arm_agent.objects.files import is_object_path
from arm_agent.scene import OBJECT_BODY, OBJECT_JOINT, Scene, WorldConfig, build_spec, draw_scene
from shared.errors import ConfigError
from shared.messages import GraspAnnotation, Header, Pose, SimModel, SimState, replace
from shared.projection import pose_matrix


# The arm folded back over its base, out of the overhead camera's view.
OBSERVE_Q = np.array([0.0, -1.2, 0.0, -2.9, 0.0, 1.9, 0.785])


def sim_time_ns(data: mujoco.MjData) -> int:
    """The world's time (``data.time``, s) as the integer ns every header stamps."""
    return int(round(data.time * 1e9))


def annotation_to_world(grasp: GraspAnnotation, pose: Pose) -> GraspAnnotation:
    """``grasp`` (object frame) expressed in the world, given the object's pose."""
    R, p = pose_matrix(pose)
    center = R @ np.asarray(grasp.center) + p
    axis = R @ np.asarray(grasp.axis)
    return replace(grasp, center=tuple(float(v) for v in center), axis=tuple(float(v) for v in axis))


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
        # A file's path names the object: keep ids short and free of separators.
        stem = Path(self.scene.object_name).name.split(".")[0] if is_object_path(self.scene.object_name) else self.scene.object_name
        self.model_id = f"{re.sub(r'[^A-Za-z0-9_-]', '_', stem)}-{seed}-{uuid.uuid4().hex[:8]}"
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
    def time_ns(self) -> int:
        return sim_time_ns(self.data)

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
                        annotations=list(self.object_spec.grasps), library=reset_names())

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

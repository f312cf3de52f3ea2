"""The simulated world as Foxglove 3-D primitives: what ``oracle-grasp view --scene`` draws.

The arm serves its compiled scene (``SimModel``: MJCF with assets) and
streams ``SimState`` (qpos); posing the model with MuJoCo's forward
kinematics gives every geom's pose. Boxes, spheres, ellipsoids, cylinders and
capsules become cubes, spheres and cylinders in one ``SceneUpdate`` on
``/scene`` (frame ``world``); planes a thin slab; meshes are left out
(counted). A planned trajectory becomes the path of the fingertips (the
``tcp`` site) as a line, by forward kinematics. Every body's pose goes on ``/tf`` as frame ``{world}/{body}``, so
the arm's links can be followed. Geoms in MuJoCo group 3 and above (hidden
collision shapes by convention) and fully transparent ones are not drawn.
"""

from __future__ import annotations

import logging
import time

import foxglove.messages as fm
import mujoco
import numpy as np

from shared.foxglove_bridge import convert as conv
from shared.foxglove_bridge.topics import TF_TOPIC, Output
from shared.messages import SimModel, SimState, Trajectory

log = logging.getLogger("oracle.view")
SCENE_TOPIC = "/scene"
TCP_SITE = "tcp"  # the point between the fingertips, on every arm model the cell loads
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
MAX_PATH_POINTS = 200
PATH_COLOUR = fm.Color(r=0.1, g=0.9, b=0.2, a=1.0)
PLANE_HALF_SIZE_M = 1.0  # an infinite plane (size 0) is drawn this large
PLANE_THICKNESS_M = 0.002
HIDDEN_GROUP = 3


class SceneDrawer:
    """One world's scene: ``set_model`` on each new model, ``draw`` on states (at most ``rate_hz``)."""

    def __init__(self, *, rate_hz: float = 10.0) -> None:
        self._period_s = 1.0 / rate_hz
        self._next_s = 0.0
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None
        self._model_id = ""
        self._world = ""
        self._geoms: list[int] = []
        self._joint_qpos: list[int] = []  # qpos addresses of joint1..7; [] when the model lacks them
        self._tcp = -1
        self.meshes_skipped = 0

    def set_model(self, sim: SimModel) -> None:
        """Compile ``sim``; a model that does not compile is logged and the old one kept."""
        if sim.model_id == self._model_id:
            return
        try:
            model = mujoco.MjModel.from_xml_string(sim.mjcf, dict(sim.assets))
        except ValueError as exc:
            log.warning("scene %s does not compile (%s); keeping the previous one", sim.model_id, exc)
            return
        self._model, self._data = model, mujoco.MjData(model)
        self._model_id, self._world = sim.model_id, sim.world
        self._geoms = [g for g in range(model.ngeom) if model.geom_group[g] < HIDDEN_GROUP and _rgba(model, g)[3] > 0]
        self.meshes_skipped = sum(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in self._geoms)
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in ARM_JOINTS]
        self._joint_qpos = [int(model.jnt_qposadr[j]) for j in joints] if min(joints) >= 0 else []
        self._tcp = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)
        log.info("scene %s of world %s: %d geoms drawn (%d meshes left out)", sim.model_id, sim.world,
                 len(self._geoms) - self.meshes_skipped, self.meshes_skipped)

    def draw(self, state: SimState, *, receive_time_ns: int) -> list[Output]:
        """The scene and the bodies' transforms at ``state``; [] when it is not due, its
        model is not known yet, or its qpos does not fit the model."""
        now = time.monotonic()
        if self._model is None or state.model_id != self._model_id or now < self._next_s:
            return []
        if state.qpos.shape != (self._model.nq,):
            return []
        self._next_s = max(self._next_s + self._period_s, now)
        self._data.qpos[:] = state.qpos
        mujoco.mj_kinematics(self._model, self._data)
        stamp = conv.timestamp(state.header.stamp_ns)
        entity = fm.SceneEntity(timestamp=stamp, frame_id=conv.WORLD_FRAME, id=f"{self._world}/scene",
                                **self._primitives())
        return [(SCENE_TOPIC, fm.SceneUpdate(entities=[entity])), (TF_TOPIC, self._bodies(stamp))]

    def plan_path(self, plan: Trajectory, *, topic: str) -> list[Output]:
        """The planned trajectory as the fingertips' path in the world (a green line on
        ``topic``), by forward kinematics from the last state drawn; [] without a model
        whose arm has joint1..7 and a ``tcp`` site."""
        if not self._joint_qpos or self._tcp < 0 or plan.q.shape[0] == 0 or plan.q.shape[1] != len(ARM_JOINTS):
            return []
        data = mujoco.MjData(self._model)  # the drawn state stays as it is
        data.qpos[:] = self._data.qpos
        step = max(1, -(-plan.q.shape[0] // MAX_PATH_POINTS))
        points = []
        for q in plan.q[::step]:
            data.qpos[self._joint_qpos] = q
            mujoco.mj_kinematics(self._model, data)
            points.append(fm.Point3(**dict(zip("xyz", (float(c) for c in data.site_xpos[self._tcp])))))
        line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, pose=_pose(np.zeros(3), np.eye(3)),
                                thickness=0.005, scale_invariant=False, points=points, color=PATH_COLOUR)
        entity = fm.SceneEntity(timestamp=conv.timestamp(plan.header.stamp_ns), frame_id=conv.WORLD_FRAME,
                                id=f"{plan.arm}/plan", lines=[line])
        return [(topic, fm.SceneUpdate(entities=[entity]))]

    def _primitives(self) -> dict[str, list]:
        cubes, spheres, cylinders = [], [], []
        m, d = self._model, self._data
        for g in self._geoms:
            kind, size = m.geom_type[g], m.geom_size[g]
            pose = _pose(d.geom_xpos[g], d.geom_xmat[g])
            colour = fm.Color(**dict(zip("rgba", (float(c) for c in _rgba(m, g)))))
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                cubes.append(fm.CubePrimitive(pose=pose, size=_vec(2 * size), color=colour))
            elif kind == mujoco.mjtGeom.mjGEOM_PLANE:
                half = [s if s > 0 else PLANE_HALF_SIZE_M for s in size[:2]]
                cubes.append(fm.CubePrimitive(pose=pose, size=fm.Vector3(x=2 * half[0], y=2 * half[1],
                                                                         z=PLANE_THICKNESS_M), color=colour))
            elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
                spheres.append(fm.SpherePrimitive(pose=pose, size=_vec([2 * size[0]] * 3), color=colour))
            elif kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
                spheres.append(fm.SpherePrimitive(pose=pose, size=_vec(2 * size), color=colour))
            elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
                cylinders.append(fm.CylinderPrimitive(pose=pose, size=_vec([2 * size[0], 2 * size[0], 2 * size[1]]),
                                                      color=colour, bottom_scale=1.0, top_scale=1.0))
            elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
                r, half = size[0], size[1]
                cylinders.append(fm.CylinderPrimitive(pose=pose, size=_vec([2 * r, 2 * r, 2 * half]),
                                                      color=colour, bottom_scale=1.0, top_scale=1.0))
                axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
                for end in (-1.0, 1.0):  # the caps, at the ends of the axis
                    spheres.append(fm.SpherePrimitive(pose=_pose(d.geom_xpos[g] + end * half * axis, d.geom_xmat[g]),
                                                      size=_vec([2 * r] * 3), color=colour))
        return {"cubes": cubes, "spheres": spheres, "cylinders": cylinders}

    def _bodies(self, stamp: fm.Timestamp) -> fm.FrameTransforms:
        m, d = self._model, self._data
        transforms = []
        for b in range(1, m.nbody):  # body 0 is the world itself
            p = d.xpos[b]
            w, x, y, z = d.xquat[b]
            name = m.body(b).name or f"body{b}"
            transforms.append(fm.FrameTransform(
                timestamp=stamp, parent_frame_id=conv.WORLD_FRAME, child_frame_id=f"{self._world}/{name}",
                translation=_vec(p), rotation=fm.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))))
        return fm.FrameTransforms(transforms=transforms)


def _rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    mat = model.geom_matid[g]
    return model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]


def _vec(v) -> fm.Vector3:
    return fm.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _pose(p: np.ndarray, xmat: np.ndarray) -> fm.Pose:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(xmat, dtype=float).reshape(9))
    return fm.Pose(position=_vec(p), orientation=fm.Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]),
                                                               w=float(q[0])))

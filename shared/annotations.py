"""Ground-truth grasp annotations of a simulated scene, seen in a camera image.

A :class:`~shared.messages.SimModel` carries the object's grasp annotations in
the object frame (centre, axis, width), the way the paper's annotators clicked
a point and drew a line. :func:`project_annotations` poses the object with a
``qpos``, carries every annotation to the camera of a
:class:`~shared.messages.FrameRef` and returns a :class:`SceneHint`: pixel
centres, image angles and depths, plus the diameter of the object's bounding
circle in the image (the normaliser of the paper's NRMSE metric).

Poses and projections are :mod:`shared.projection`'s.

    OracleGraspError
     └── AnnotationError  the model does not compile, names an unknown body, or qpos does not fit
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from shared.errors import OracleGraspError
from shared.memo import Memo
from shared.messages import FrameRef, SimModel
from shared.projection import Camera

if TYPE_CHECKING:
    import mujoco

# mujoco and cv2 are imported where they are used: the reasoner imports this module
# for its types alone and should not pay for a physics engine it never runs.

MODEL_CACHE_SIZE = 4  # compiled scenes kept, by model_id (a scene is ~ a few MB)
VISIBLE_GROUPS = np.array([1, 1, 1, 0, 0, 0], np.uint8)  # geom groups MuJoCo's renderer draws by default


class AnnotationError(OracleGraspError):
    """Annotations cannot be projected: the scene does not compile, the object
    body is unknown, or qpos does not match the model."""


@dataclass(frozen=True, kw_only=True)
class PixelAnnotation:
    """A ground-truth grasp seen in the original image: centre (u, v) in pixels,
    axis angle (rad, x right, y down) in [−π/2, π/2), depth of the centre (m,
    inside the part). ``surface_depth_m`` is the depth of the surface the
    camera sees at (u, v) (what an annotator reads off the depth image where
    they clicked; 0 when the ray meets nothing). ``length_px`` is the part's
    length along the axis in the image (0 when the library gives none);
    ``symmetric`` parts have an angle that says nothing (any axis will do)."""

    u: float
    v: float
    angle_rad: float
    depth_m: float = 0.0
    label: str = ""
    surface_depth_m: float = 0.0
    length_px: float = 0.0
    symmetric: bool = False


@dataclass(frozen=True, kw_only=True)
class SceneHint:
    """What the cell knows about the frame beyond its pixels. Only the
    annotation oracle reads it; LMM and geometric oracles must ignore it."""

    annotations: list[PixelAnnotation] = field(default_factory=list)
    object_diameter_px: float = 0.0  # bounding-circle diameter of the object in the image
    object_name: str = ""  # the library name of the object ("mug"), "" when unknown


class _CompiledScene:
    """One compiled SimModel and its MjData; ``lock`` guards the data."""

    def __init__(self, sim: SimModel) -> None:
        import mujoco

        try:
            self.model = mujoco.MjModel.from_xml_string(sim.mjcf, dict(sim.assets))
        except ValueError as exc:
            raise AnnotationError(f"scene {sim.model_id!r} does not compile: {exc}") from exc
        self.data = mujoco.MjData(self.model)
        self.lock = threading.Lock()
        self.body_id = self._body_id(sim.object_body)
        self.samples_body = _subtree_surface_points(self.model, self.body_id)

    def _body_id(self, name: str) -> int:
        import mujoco

        body_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body_id < 0:
            names = [self.model.body(i).name for i in range(self.model.nbody)]
            raise AnnotationError(f"object body {name!r} is not in the scene. Available bodies: {names}")
        return body_id


_scenes: Memo[_CompiledScene] = Memo(MODEL_CACHE_SIZE)


def _compiled(sim: SimModel) -> _CompiledScene:
    # Keyed by model_id and object body: a new scene always gets a new model_id.
    return _scenes.get((sim.world, sim.model_id, sim.object_body), lambda: _CompiledScene(sim))


def project_annotations(sim: SimModel, qpos: np.ndarray, frame: FrameRef) -> SceneHint:
    """The annotations of ``sim``'s object, posed by ``qpos``, in ``frame``'s image.

    Annotations whose centre lies behind the camera are left out (they cannot
    be seen); the others keep the model's order, so the first is the primary.
    Raises AnnotationError when the scene does not compile, the object body is
    unknown, or ``qpos`` does not have the model's ``nq`` entries.
    """
    import mujoco

    scene = _compiled(sim)
    qpos = np.asarray(qpos, dtype=float).ravel()
    if qpos.shape[0] != scene.model.nq:
        raise AnnotationError(f"qpos has {qpos.shape[0]} entries; scene {sim.model_id!r} needs nq={scene.model.nq}")
    with scene.lock:
        scene.data.qpos[:] = qpos
        mujoco.mj_kinematics(scene.model, scene.data)
        R_world_obj = scene.data.xmat[scene.body_id].reshape(3, 3).copy()
        p_world_obj = scene.data.xpos[scene.body_id].copy()
        surface_world = _posed_points(scene)
        camera = Camera(frame)
        annotations = []
        for ann in sim.annotations:
            centre_world = p_world_obj + R_world_obj @ np.asarray(ann.center, dtype=float)
            axis_world = R_world_obj @ np.asarray(ann.axis, dtype=float)
            projected = camera.project_axis(centre_world, axis_world)
            if projected is not None:
                u, v, angle, depth = projected
                half = 0.5 * ann.length_m * axis_world
                annotations.append(PixelAnnotation(
                    u=u, v=v, angle_rad=angle, depth_m=depth, label=ann.label, symmetric=ann.symmetric,
                    surface_depth_m=_surface_depth(scene, camera, u, v),
                    length_px=_image_length(camera, centre_world - half, centre_world + half)))
    return SceneHint(
        annotations=annotations,
        object_diameter_px=_enclosing_diameter(camera, surface_world),
        object_name=sim.object_name,
    )


def _surface_depth(scene: _CompiledScene, camera: Camera, u: float, v: float) -> float:
    """z-depth (m) of the first visible surface along the ray through pixel (u, v);
    0 when it meets none. Called with ``scene.lock`` held, after mj_kinematics."""
    import mujoco

    ray_cv = np.array([(u - camera.c[0]) / camera.f[0], (v - camera.c[1]) / camera.f[1], 1.0])
    ray_world = camera.R_cv_world.T @ ray_cv  # z-component 1 in the camera: the distance is the z-depth
    hit = np.zeros(1, np.int32)
    # Groups 0-2 are what the renderer draws; mj_ray skips transparent geoms itself.
    z = mujoco.mj_ray(scene.model, scene.data, camera.p_world_cam, ray_world, VISIBLE_GROUPS, 1, -1, hit)
    return float(z) if z > 0.0 else 0.0


def _image_length(camera: Camera, a_world: np.ndarray, b_world: np.ndarray) -> float:
    """Pixel distance between the projections of two world points (0 if one is behind)."""
    p_cam = camera.to_camera(np.stack([a_world, b_world]))
    if (p_cam[:, 2] <= 1e-6).any():
        return 0.0
    uv = camera.project(p_cam)
    return float(np.linalg.norm(uv[0] - uv[1]))


def _enclosing_diameter(camera: Camera, p_world: np.ndarray) -> float:
    """Diameter (px) of the smallest circle around the projections of the
    points in front of the camera; 0 when none is."""
    import cv2

    p_cam = camera.to_camera(p_world)
    p_cam = p_cam[p_cam[:, 2] > 1e-6]
    if p_cam.shape[0] == 0:
        return 0.0
    _, radius = cv2.minEnclosingCircle(camera.project(p_cam).astype(np.float32))
    return 2.0 * float(radius)


def _subtree_geoms(model: mujoco.MjModel, body_id: int) -> list[int]:
    bodies = {body_id}
    for b in range(body_id + 1, model.nbody):  # children always come after their parent
        if model.body_parentid[b] in bodies:
            bodies.add(b)
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies]


def _subtree_surface_points(model: mujoco.MjModel, body_id: int) -> list[tuple[int, np.ndarray]]:
    """(geom id, surface points (N, 3) in the geom frame) for every visible geom of the body's subtree."""
    return [(g, pts) for g in _subtree_geoms(model, body_id) if (pts := _geom_points(model, g)) is not None]


def _posed_points(scene: _CompiledScene) -> np.ndarray:
    # Called with scene.lock held, after mj_kinematics.
    posed = [scene.data.geom_xpos[g] + pts @ scene.data.geom_xmat[g].reshape(3, 3).T for g, pts in scene.samples_body]
    if not posed:
        return scene.data.xpos[scene.body_id].reshape(1, 3).copy()
    return np.concatenate(posed)


def _unit_sphere(n: int = 96) -> np.ndarray:
    # A Fibonacci sphere: even coverage, deterministic.
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z**2)
    phi = np.pi * (1.0 + 5**0.5) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _ring(n: int = 48) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.stack([np.cos(t), np.sin(t)], axis=1)


def _geom_points(model: mujoco.MjModel, g: int) -> np.ndarray | None:
    """Points on the surface of geom ``g`` in its own frame (enough to bound its
    image); None for planes, heightfields and invisible (collision-only) geoms."""
    import mujoco

    gtype = mujoco.mjtGeom(model.geom_type[g])
    size = model.geom_size[g]
    if model.geom_rgba[g][3] == 0.0:
        return None
    if gtype == mujoco.mjtGeom.mjGEOM_BOX:
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        return corners * size
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        return _unit_sphere() * size[0]
    if gtype == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return _unit_sphere() * size
    if gtype in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
        ring = _ring() * size[0]
        rims = [np.column_stack([ring, np.full(len(ring), h)]) for h in (-size[1], size[1])]
        if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            cap = _unit_sphere() * size[0]
            rims += [cap + [0.0, 0.0, size[1]], cap - [0.0, 0.0, size[1]]]
        return np.concatenate(rims)
    if gtype == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[g]
        start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        return np.asarray(model.mesh_vert[start : start + count], dtype=float)
    return None

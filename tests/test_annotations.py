"""Projection of object-frame grasp annotations into a rendered MuJoCo image.

The scene is a small MJCF of our own: a box with a free joint carrying small
marker spheres exactly where the annotations are, and an oblique camera. The
marker pixels found by MuJoCo's segmentation renderer must coincide with the
projected annotation centres, and the object's pixels with its bounding circle.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import mujoco
import numpy as np
import pytest

from shared.annotations import AnnotationError, _compiled, project_annotations

from shared.messages import FrameRef, GraspAnnotation, Header, Intrinsics, Pose, SimModel
from shared.projection import wrap_half_turn

W, H = 320, 240
HALF = (0.06, 0.03, 0.02)  # box half sizes (m)
# Marker spheres (object frame) on the top face: the annotated centre, then ±3 cm along the axis.
CENTRE = np.array([0.03, 0.0, HALF[2]])
AXIS = np.array([1.0, 0.0, 0.0])
MARKERS = [CENTRE, CENTRE - 0.03 * AXIS, CENTRE + 0.03 * AXIS]

MJCF = f"""
<mujoco model="projection-test">
  <visual><global offwidth="{W}" offheight="{H}"/></visual>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="1 1 0.01" rgba="0.3 0.3 0.3 1"/>
    <camera name="oblique" pos="0.35 -0.30 0.45" xyaxes="0.65 0.76 0 -0.45 0.39 0.80" fovy="50"/>
    <body name="widget" pos="0 0 0.02">
      <freejoint/>
      <geom name="box" type="box" size="{HALF[0]} {HALF[1]} {HALF[2]}" rgba="0.2 0.4 0.9 1"/>
      {"".join(f'<geom name="m{i}" type="sphere" size="0.005" pos="{p[0]} {p[1]} {p[2]}" rgba="1 0 0 1" contype="0" conaffinity="0"/>' for i, p in enumerate(MARKERS))}
    </body>
  </worldbody>
</mujoco>
"""


def sim_model(*, model_id: str = "m1", body: str = "widget", mjcf: str = MJCF) -> SimModel:
    annotations = [
        GraspAnnotation(center=tuple(CENTRE), axis=tuple(AXIS), width_m=0.06, label="top"),
        GraspAnnotation(center=(0.0, 0.0, 5.0), axis=(0.0, 1.0, 0.0), width_m=0.06, label="far above"),
    ]
    return SimModel(header=Header(), world="test", model_id=model_id, mjcf=mjcf, cameras=["oblique"],
                    object_name="widget box", object_body=body, annotations=annotations)


def posed_qpos(model: mujoco.MjModel) -> np.ndarray:
    qpos = model.qpos0.copy()
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, np.array([0.2, -0.3, 1.0]) / np.linalg.norm([0.2, -0.3, 1.0]), 1.3)
    qpos[:7] = [0.02, -0.01, 0.06, *quat]
    return qpos


@pytest.fixture(scope="module")
def rendered():
    """(sim, qpos, frame, geom-id image) of the posed box seen by the oblique camera."""
    sim = sim_model()
    model = mujoco.MjModel.from_xml_string(sim.mjcf)
    data = mujoco.MjData(model)
    qpos = posed_qpos(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    cam = model.camera("oblique").id
    with mujoco.Renderer(model, height=H, width=W) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera="oblique")
        seg = renderer.render()[:, :, 0].copy()  # geom id per pixel, -1 = none
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, data.cam_xmat[cam])
    fy = (H / 2) / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    frame = FrameRef(camera="oblique", header=Header(), intrinsics=Intrinsics(fx=fy, fy=fy, cx=W / 2, cy=H / 2),
                     T_world_camera=Pose(p=tuple(data.cam_xpos[cam]), q_wxyz=tuple(quat)), width=W, height=H)
    return sim, model, qpos, frame, seg


def pixel_centroid(mask: np.ndarray) -> np.ndarray:
    # Pixel (row r, column c) covers [c, c+1) x [r, r+1) in continuous image coordinates.
    rows, cols = np.nonzero(mask)
    assert rows.size > 0, "the marker is not visible"
    return np.array([cols.mean() + 0.5, rows.mean() + 0.5])


def test_projected_centre_lands_on_the_rendered_marker(rendered):
    sim, model, qpos, frame, seg = rendered
    hint = project_annotations(sim, qpos, frame)
    centre = hint.annotations[0]
    marker = pixel_centroid(seg == model.geom("m0").id)
    assert np.hypot(centre.u - marker[0], centre.v - marker[1]) < 1.5
    assert centre.label == "top" and hint.object_name == "widget box"


def test_projected_axis_follows_the_rendered_markers(rendered):
    sim, model, qpos, frame, seg = rendered
    centre = project_annotations(sim, qpos, frame).annotations[0]
    a, b = (pixel_centroid(seg == model.geom(f"m{i}").id) for i in (1, 2))
    seen = wrap_half_turn(np.arctan2(b[1] - a[1], b[0] - a[0]))
    error = abs(wrap_half_turn(centre.angle_rad - seen))
    assert -np.pi / 2 <= centre.angle_rad < np.pi / 2
    assert np.rad2deg(error) < 3.0


def test_depth_is_the_distance_along_the_optical_axis(rendered):
    sim, model, qpos, frame, seg = rendered
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    cam = model.camera("oblique").id
    marker_world = data.geom_xpos[model.geom("m0").id]
    # MuJoCo cameras look along their −z axis: depth is minus the camera-frame z.
    expected = -(data.cam_xmat[cam].reshape(3, 3).T @ (marker_world - data.cam_xpos[cam]))[2]
    assert project_annotations(sim, qpos, frame).annotations[0].depth_m == pytest.approx(expected, abs=1e-9)


def test_bounding_circle_encloses_the_rendered_object(rendered):
    sim, model, qpos, frame, seg = rendered
    hint = project_annotations(sim, qpos, frame)
    object_ids = [model.geom(n).id for n in ("box", "m0", "m1", "m2")]
    rows, cols = np.nonzero(np.isin(seg, object_ids))
    corners = np.concatenate([np.stack([cols + dx, rows + dy], axis=1) for dx in (0, 1) for dy in (0, 1)])
    _, radius = cv2.minEnclosingCircle(corners.astype(np.float32))
    assert hint.object_diameter_px == pytest.approx(2 * radius, abs=2.5)
    assert hint.object_diameter_px > 40  # the box fills a good part of the view


def test_annotation_behind_the_camera_is_left_out(rendered):
    sim, model, qpos, frame, seg = rendered
    labels = [a.label for a in project_annotations(sim, qpos, frame).annotations]
    assert labels == ["top"]


def test_compiled_scene_is_reused_per_model_id(rendered):
    sim = rendered[0]
    assert _compiled(sim) is _compiled(sim_model())
    assert _compiled(sim) is not _compiled(sim_model(model_id="m2"))


def test_unknown_body_lists_the_bodies(rendered):
    frame, qpos = rendered[3], rendered[2]
    with pytest.raises(AnnotationError, match="Available bodies: .*widget"):
        project_annotations(sim_model(model_id="m3", body="mug"), qpos, frame)


def test_wrong_qpos_length_says_what_is_needed(rendered):
    sim, frame = rendered[0], rendered[3]
    with pytest.raises(AnnotationError, match="nq=7"):
        project_annotations(sim, np.zeros(3), frame)


def test_broken_mjcf_is_an_annotation_error(rendered):
    with pytest.raises(AnnotationError, match="does not compile"):
        project_annotations(sim_model(model_id="broken", mjcf="<mujoco><worldbody>"), np.zeros(7), rendered[3])


def test_wrap_half_turn_stays_in_its_half_open_range():
    for a in (np.pi / 2, -np.pi / 2, np.nextafter(np.pi / 2, 0.0), 3 * np.pi / 2, -1e-17, 7.0):
        w = wrap_half_turn(a)
        assert -np.pi / 2 <= w < np.pi / 2, a
    assert wrap_half_turn(np.pi / 2) == -np.pi / 2

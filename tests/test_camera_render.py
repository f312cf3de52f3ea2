"""The MuJoCo renderer against a scene whose geometry is known: depth is metric,
intrinsics and pose deproject pixels back to the world within 2 mm."""

from __future__ import annotations

import math

import numpy as np
import pytest

from camera_agent.errors import SceneError
from camera_agent.render import RenderConfig, SceneRenderer, load_model
from shared.projection import intrinsics_from_fovy

TABLE_Z = 0.30  # top face of the table box
BOX = (0.05, -0.04, 0.02)  # centre x, y and half side of a cube resting on the table
CAM_Z = 1.0
W, H = 640, 480
FOVY = 60.0

SCENE = f"""
<mujoco>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom type="box" pos="0 0 {TABLE_Z / 2}" size="0.6 0.6 {TABLE_Z / 2}" rgba="0.5 0.5 0.5 1"/>
    <body name="cube" pos="{BOX[0]} {BOX[1]} {TABLE_Z + BOX[2]}">
      <freejoint/>
      <geom type="box" size="{BOX[2]} {BOX[2]} {BOX[2]}" rgba="1 0 0 1"/>
    </body>
    <camera name="down" pos="0 0 {CAM_Z}" xyaxes="1 0 0 0 1 0" fovy="{FOVY}"/>
    <camera name="tilted" pos="0.5 -0.4 0.9" xyaxes="0.6 0.8 0 -0.5 0.375 0.78" fovy="{FOVY}"/>
  </worldbody>
</mujoco>
"""


def rotation(q_wxyz) -> np.ndarray:
    w, x, y, z = q_wxyz
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def deproject(u: float, v: float, z: float, intr, pose) -> np.ndarray:
    """Pixel (u, v) at z-depth z to the world, through T_world_camera (MuJoCo camera: +y up, looks along −z)."""
    p_camera = np.array([(u - intr.cx) / intr.fx * z, -(v - intr.cy) / intr.fy * z, -z])
    return np.asarray(pose.p) + rotation(pose.q_wxyz) @ p_camera


def project(p_world, intr, pose) -> tuple[float, float]:
    p_camera = rotation(pose.q_wxyz).T @ (np.asarray(p_world) - np.asarray(pose.p))
    z = -p_camera[2]
    return intr.cx + intr.fx * p_camera[0] / z, intr.cy - intr.fy * p_camera[1] / z


def depth_at(depth_m: np.ndarray, u: float, v: float) -> float:
    """Depth at a sub-pixel point of a flat surface: 1/z is bilinear in the pixel coordinates."""
    u0, v0 = int(math.floor(u)), int(math.floor(v))
    a, b = u - u0, v - v0
    inv = 1.0 / depth_m[v0:v0 + 2, u0:u0 + 2].astype(np.float64)
    return 1.0 / ((1 - b) * ((1 - a) * inv[0, 0] + a * inv[0, 1]) + b * ((1 - a) * inv[1, 0] + a * inv[1, 1]))


@pytest.fixture(scope="module")
def model():
    return load_model(SCENE, width=W, height=H)


def _render(model, camera: str, qpos=None):
    with SceneRenderer(model, RenderConfig(camera=camera, width=W, height=H)) as renderer:
        renderer.set_state(model.qpos0.copy() if qpos is None else qpos)
        return renderer.render()


def test_table_depth_and_box_top_are_metric(model):
    view = _render(model, "down")
    assert view.rgb.shape == (H, W, 3) and view.depth_m.shape == (H, W)
    # A table pixel well away from the cube, and the cube's centre pixel.
    assert view.depth_m[20, 20] == pytest.approx(CAM_Z - TABLE_Z, abs=0.002)
    f = view.intrinsics.fx
    u = view.intrinsics.cx + f * BOX[0] / (CAM_Z - TABLE_Z - 2 * BOX[2])
    v = view.intrinsics.cy - f * BOX[1] / (CAM_Z - TABLE_Z - 2 * BOX[2])  # image rows go down, world y up
    assert view.depth_m[round(v), round(u)] == pytest.approx(CAM_Z - TABLE_Z - 2 * BOX[2], abs=0.002)
    assert tuple(view.rgb[round(v), round(u)])[0] > 150 > view.rgb[round(v), round(u)][1]  # red cube


def test_known_points_deproject_to_the_world_from_a_tilted_camera(model):
    view = _render(model, "tilted")
    # Every table pixel deprojects onto the plane z = TABLE_Z; cube-top pixels onto its top face.
    rows, cols = np.nonzero(view.depth_m > 0)
    idx = np.linspace(0, len(rows) - 1, 400).astype(int)
    points = np.array([deproject(c, r, view.depth_m[r, c], view.intrinsics, view.T_world_camera)
                       for r, c in zip(rows[idx], cols[idx])])
    on_table = np.abs(points[:, 2] - TABLE_Z) < 0.01
    assert on_table.sum() > 300
    assert np.abs(points[on_table, 2] - TABLE_Z).max() < 0.002
    # Known points: the cube's top centre and a table point, projected with the published
    # intrinsics and pose, read back from the depth image to where they are.
    for known in ([BOX[0], BOX[1], TABLE_Z + 2 * BOX[2]], [-0.2, 0.25, TABLE_Z]):
        u, v = project(known, view.intrinsics, view.T_world_camera)
        back = deproject(u, v, depth_at(view.depth_m, u, v), view.intrinsics, view.T_world_camera)
        assert np.linalg.norm(back - known) < 0.002, (known, back)


def test_pixel_centres_are_at_integer_coordinates(model):
    # A cube edge placed at a known sub-pixel column: pixel centres at integers
    # (cx = (W-1)/2) put the first cube column where the edge says.
    intr = intrinsics_from_fovy(FOVY, width=W, height=H)
    top_depth = CAM_Z - TABLE_Z - 2 * BOX[2]
    for offset_px in (0.3, 0.7):
        left_edge_u = 200 + offset_px  # continuous column of the cube's left edge
        x_edge = (left_edge_u - intr.cx) / intr.fx * top_depth
        qpos = model.qpos0.copy()
        qpos[0], qpos[1] = x_edge + BOX[2], 0.0
        view = _render(model, "down", qpos)
        row = view.depth_m[round(intr.cy)]
        first_cube_col = int(np.nonzero(np.abs(row - top_depth) < 0.002)[0][0])
        assert first_cube_col == math.ceil(left_edge_u), (offset_px, first_cube_col)


def test_unknown_camera_lists_the_cameras(model):
    with pytest.raises(SceneError, match=r"no camera 'nope'.*\['down', 'tilted'\]"):
        SceneRenderer(model, RenderConfig(camera="nope", width=W, height=H))


def test_scene_that_does_not_compile_is_a_scene_error():
    with pytest.raises(SceneError, match="does not compile"):
        load_model("<mujoco><worldbody><geom type='nosuch'/></worldbody></mujoco>")


def test_intrinsics_from_fovy():
    intr = intrinsics_from_fovy(90.0, width=640, height=480)
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == pytest.approx((240.0, 240.0, 319.5, 239.5))

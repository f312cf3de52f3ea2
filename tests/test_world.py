"""The cell's world: seeded scenes, placement in reach, cameras, the exported model."""

from __future__ import annotations

import math

import cv2
import mujoco
import numpy as np
import pytest

from arm_agent import franka
from arm_agent.objects import object_names
from arm_agent.scene import CAMERAS, OBJECT_BODY, TABLE_TOP_Z, WorldConfig, draw_scene
from arm_agent.truth import object_extent
from arm_agent.world import OBSERVE_Q, World, load_world_mjcf
from shared.codec import decode, encode
from shared.errors import ConfigError
from shared.messages import SimModel, SimState
from tests.helpers.mesh_panda import write_mesh_panda

CONFIG = WorldConfig()


@pytest.fixture(scope="module")
def world():
    return World(seed=0)


def test_same_seed_same_scene_and_state():
    a, b = World(seed=42), World(seed=42)
    assert a.scene == b.scene
    np.testing.assert_array_equal(a.qpos, b.qpos)
    assert a.model_id != b.model_id  # two scenes, even if alike, are two models for a renderer


def test_different_seeds_differ():
    scenes = [draw_scene(seed, config=CONFIG) for seed in range(20)]
    assert len({s.object_name for s in scenes}) >= 6
    assert len({(round(s.x, 6), round(s.y, 6), round(s.yaw, 6)) for s in scenes}) == 20
    named = [draw_scene(seed, config=CONFIG, object_name="mug") for seed in range(2)]
    assert named[0].palette != named[1].palette


def test_every_object_is_drawn_over_many_seeds():
    drawn = {draw_scene(seed, config=CONFIG).object_name for seed in range(300)}
    assert drawn == set(object_names())


@pytest.mark.parametrize("seed", range(0, 200, 7))
def test_grasp_centres_land_in_the_top_down_reach_box(world, seed):
    world.reset(seed=seed)
    for grasp in world.annotations_world():
        assert CONFIG.reach_x_m[0] - 0.01 <= grasp.center[0] <= CONFIG.reach_x_m[1] + 0.01
        assert CONFIG.reach_y_m[0] - 0.01 <= grasp.center[1] <= CONFIG.reach_y_m[1] + 0.01
        assert grasp.center[2] > TABLE_TOP_Z


def test_reset_without_seed_takes_the_next_one_and_changes_the_model_id(world):
    world.reset(seed=10)
    first = world.model_id
    scene = world.reset()
    assert scene.seed == 11 and world.model_id != first
    world.reset(seed=10)
    assert world.model_id != first


def test_annotations_follow_the_object_pose(world):
    world.reset(seed=4, object_name="hammer")
    scene = world.scene
    grip = world.annotations_world()[0]
    local = world.object_spec.grasps[0]
    c, s = math.cos(scene.yaw), math.sin(scene.yaw)
    expected_xy = (scene.x + c * local.center[0] - s * local.center[1], scene.y + s * local.center[0] + c * local.center[1])
    assert grip.center[:2] == pytest.approx(expected_xy, abs=2e-3)
    assert grip.axis[:2] == pytest.approx((c, s), abs=1e-2)
    assert grip.width_m == local.width_m and grip.label == "grip"


def test_exported_model_reproduces_the_world_from_qpos(world):
    world.reset(seed=5)
    world.set_arm(np.array([0.4, -0.3, 0.2, -2.0, 0.3, 1.8, -0.4]), gripper_width_m=0.03)
    world.step(200)
    sim_model = decode(encode(world.to_sim_model("sim")), SimModel)
    remote = load_world_mjcf(sim_model.mjcf, sim_model.assets)
    data = mujoco.MjData(remote)
    sim_state = decode(encode(world.to_sim_state("sim", seq=3)), SimState)
    data.qpos[:] = sim_state.qpos
    mujoco.mj_forward(remote, data)
    assert remote.nbody == world.model.nbody and remote.nq == world.model.nq
    np.testing.assert_allclose(data.xpos, world.data.xpos, atol=1e-6)
    np.testing.assert_allclose(data.xquat, world.data.xquat, atol=1e-5)
    np.testing.assert_allclose(data.cam_xpos, world.data.cam_xpos, atol=1e-6)
    obj = remote.body(sim_model.object_body).id
    np.testing.assert_allclose(world.object_pose().p, data.xpos[obj], atol=1e-9)
    assert sim_model.model_id == sim_state.model_id == world.model_id
    assert sim_model.object_name == world.scene.object_name and sim_model.object_body == OBJECT_BODY
    assert sim_model.annotations == list(world.object_spec.grasps)
    assert sim_state.header.stamp_ns == world.time_ns > 0


def test_model_has_the_cameras_offscreen_buffer_and_grasp_contact_settings(world):
    model = world.model
    assert [model.camera(i).name for i in range(model.ncam)] == list(CAMERAS)
    assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 960
    for camera in CAMERAS:  # 640 x 480 by default, both
        assert tuple(model.cam_resolution[model.camera(camera).id]) == CONFIG.overhead_size == (640, 480)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.impratio == 10.0 and 0.001 <= model.opt.timestep <= 0.002
    assert all(not model.light_castshadow[i] for i in range(model.nlight))
    obj = model.body(OBJECT_BODY).id
    touching = [g for g in range(model.ngeom) if model.geom_bodyid[g] == obj and model.geom_contype[g]]
    assert touching and all(model.geom_condim[g] == 4 for g in touching)


def _pixel(world, camera, p_world):
    """(u, v) of a world point in a MuJoCo camera (looks along −z, +y up)."""
    cam = world.model.camera(camera).id
    R = world.data.cam_xmat[cam].reshape(3, 3)
    p = R.T @ (np.asarray(p_world) - world.data.cam_xpos[cam])
    w, h = world.model.cam_resolution[cam]
    f = (h / 2) / math.tan(math.radians(world.model.cam_fovy[cam]) / 2)
    return w / 2 + f * p[0] / -p[2], h / 2 - f * p[1] / -p[2]


def test_overhead_camera_looks_down_and_sees_the_whole_reach_box(world):
    world.reset(seed=0)
    cam = world.model.camera("overhead").id
    assert world.data.cam_xmat[cam].reshape(3, 3)[:, 2] == pytest.approx([0, 0, 1], abs=1e-9)
    w, h = CONFIG.overhead_size
    corners = [(x, y, TABLE_TOP_Z) for x in CONFIG.reach_x_m for y in CONFIG.reach_y_m]
    pixels = np.array([_pixel(world, "overhead", c) for c in corners])
    assert np.all(pixels[:, 0] > 0.1 * w) and np.all(pixels[:, 0] < 0.9 * w)
    assert np.all(pixels[:, 1] > 0.1 * h) and np.all(pixels[:, 1] < 0.9 * h)
    # The workspace fills most of the image: it spans over half of it each way.
    assert np.ptp(pixels[:, 0]) > 0.5 * w and np.ptp(pixels[:, 1]) > 0.4 * h
    # The robot base is at the bottom of the image.
    assert _pixel(world, "overhead", (0.2, 0.0, TABLE_TOP_Z))[1] > h


@pytest.mark.parametrize("name", object_names())
def test_the_whole_object_is_inside_the_overhead_image(world, name):
    # Grasp centres in reach are not enough: a frying pan's rim or a brush's
    # head cut by the image edge is an object the reasoner cannot see whole.
    w, h = CONFIG.overhead_size
    for seed in range(0, 40, 3):
        world.reset(seed=seed, object_name=name)
        pixels = np.array([_pixel(world, "overhead", c) for c in object_extent(world.model, world.data, OBJECT_BODY)])
        assert np.all((pixels[:, 0] >= 0) & (pixels[:, 0] <= w) & (pixels[:, 1] >= 0) & (pixels[:, 1] <= h)), seed


def test_hand_camera_looks_along_the_approach_direction(world):
    world.set_arm(franka.HOME_Q, gripper_width_m=0.08)
    cam = world.model.camera("hand").id
    hand = world.model.body(franka.HAND_BODY).id
    view = -world.data.cam_xmat[cam].reshape(3, 3)[:, 2]
    assert view == pytest.approx(world.data.xmat[hand].reshape(3, 3)[:, 2], abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_overhead_view_of_the_object_is_not_blocked_by_the_arm_at_observe(world, seed):
    world.reset(seed=seed)
    np.testing.assert_allclose(world.qpos[:7], OBSERVE_Q, atol=2e-3)
    with mujoco.Renderer(world.model, 480, 640) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(world.data, camera="overhead")
        seg = renderer.render()
    body_of_geom = world.model.geom_bodyid
    seen = seg[..., 0][seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM]
    bodies = set(body_of_geom[np.unique(seen)])
    assert world.model.body(OBJECT_BODY).id in bodies
    arm = {world.model.body(f"link{i}").id for i in range(1, 8)} | {world.model.body(franka.HAND_BODY).id}
    assert not bodies & arm


def test_config_errors_name_the_allowed_values():
    with pytest.raises(ConfigError, match="0.0005..0.004"):
        WorldConfig(timestep_s=0.01)
    with pytest.raises(ConfigError, match="reach_x_m"):
        WorldConfig(reach_x_m=(0.5, 0.4))
    with pytest.raises(ConfigError, match="offscreen_size"):
        WorldConfig(overhead_size=(2000, 1500))
    with pytest.raises(ConfigError, match="available"):
        World(seed=0, object_name="anvil")


def test_a_mesh_robot_model_replaces_the_bundled_one_and_travels_in_the_export(tmp_path):
    path = write_mesh_panda(tmp_path)
    # Menagerie's model carries a keyframe sized for the robot alone; the cell adds the object's joint.
    path.write_text(path.read_text().replace(
        "</mujoco>", '<keyframe><key name="home" qpos="0 0 0 -1.57 0 1.57 -0.785 0.04 0.04"/></keyframe></mujoco>'))
    world = World(WorldConfig(robot_mjcf=str(path)), seed=1)
    assert world.model.nq == 16 and world.model.nmesh == 1 and world.model.body(OBJECT_BODY).id >= 0
    sim_model = decode(encode(world.to_sim_model("sim")), SimModel)
    remote = load_world_mjcf(sim_model.mjcf, sim_model.assets)  # no file needed on the renderer's machine
    assert remote.nmesh == 1 and remote.nq == world.model.nq
    with pytest.raises(ConfigError, match="no such file"):
        WorldConfig(robot_mjcf=str(tmp_path / "none.xml"))


def test_world_time_runs_on_across_resets():
    # Frames and grasp requests compare stamps with world time: a new scene
    # starting at t=0 would make the previous scene's frames look fresh.
    world = World(seed=0)
    t_first = world.time_ns
    world.reset(seed=1)
    assert world.time_ns > t_first


def test_every_object_stands_out_from_the_table_in_the_overhead_view(world):
    # What a person or an oracle looks at: the object's pixels must differ from
    # the table's colour (CIELAB ΔE; ~2 is barely visible, > 15 is plain).
    for name in object_names():
        world.reset(seed=0, object_name=name)
        with mujoco.Renderer(world.model, 120, 160) as renderer:  # a new scene is a new model
            renderer.update_scene(world.data, camera="overhead")
            rgb = renderer.render().copy()
            renderer.enable_segmentation_rendering()
            renderer.update_scene(world.data, camera="overhead")
            seg = renderer.render()
        geom = np.where(seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, seg[..., 0], -1)
        on_object = (geom >= 0) & (world.model.geom_bodyid[geom] == world.model.body(OBJECT_BODY).id)
        on_table = geom == world.model.geom("table_top").id
        lab = cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)
        table = np.median(lab[on_table], axis=0)
        delta = np.linalg.norm(lab[on_object] - table, axis=1)
        assert on_object.sum() > 20, name
        assert np.median(delta) > 15.0, f"{name}: median ΔE {np.median(delta):.1f} from the table"
        # Lit, not washed out: the table is neither dark nor white.
        assert 35.0 < table[0] < 85.0, f"table lightness L* {table[0]:.0f}"

"""The object library: every object builds, weighs what it should, rests on the
table, and its grasp annotations are real grasps for the Franka hand."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from arm_agent import franka
from arm_agent.objects import LIBRARY, get_object, object_names
from arm_agent.objects.base import MAX_GRASP_WIDTH_M, MAX_MASS_KG, MIN_MASS_KG, ObjectSpec, box, grasp
from arm_agent.scene import OBJECT_BODY, TABLE_TOP_Z
from arm_agent.world import World
from shared.errors import ConfigError

REQUIRED = ("mug", "hammer", "frying pan", "kitchen knife", "screwdriver", "brush", "kettle", "spatula", "wrench",
            "cardboard box", "bottle", "toothpaste tube", "remote control", "saucepan", "stapler")


@pytest.fixture(scope="module")
def world():
    return World(seed=0)


def _tilt_deg(quat) -> float:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat, dtype=float))
    return float(np.degrees(np.arccos(np.clip(R[8], -1.0, 1.0))))


def test_library_has_the_everyday_objects():
    assert set(REQUIRED) <= set(object_names())
    assert len(LIBRARY) >= 15


def test_unknown_object_names_the_available_ones():
    with pytest.raises(ConfigError, match="available: mug, "):
        get_object("teapot")


@pytest.mark.parametrize("name", object_names())
def test_object_builds_alone_and_weighs_like_the_real_thing(name):
    obj = get_object(name)
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="o")
    obj.build(body, obj.palette)
    model = spec.compile()
    mass = model.body_subtreemass[model.body("o").id]
    assert MIN_MASS_KG <= mass <= MAX_MASS_KG
    # Every geom sits above the object's table plane (z = 0 in its frame).
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for g in range(model.ngeom):
        assert data.geom_xpos[g][2] > 0.0
    assert obj.description and obj.palette


@pytest.mark.parametrize("name", object_names())
def test_annotations_are_grasps_a_franka_hand_can_make(name):
    for ann in get_object(name).grasps:
        assert 0.0 < ann.width_m <= MAX_GRASP_WIDTH_M
        assert np.linalg.norm(ann.axis) == pytest.approx(1.0)
        # Top-down: the part runs horizontally, the pads reach it above the table.
        assert abs(ann.axis[2]) < 0.1
        assert ann.center[2] >= 0.0115
        assert ann.label


@pytest.mark.parametrize("name", object_names())
def test_object_dropped_on_the_table_settles_where_it_was_put_and_stays_upright(world, name):
    scene = world.reset(seed=11, object_name=name)
    free = world.model.joint("object_free")
    world.data.qpos[free.qposadr[0] + 2] += 0.02
    world.data.qvel[free.dofadr[0]:free.dofadr[0] + 6] = 0.0
    world.step(750)
    pose = world.object_pose()
    assert np.hypot(pose.p[0] - scene.x, pose.p[1] - scene.y) < 0.02
    assert abs(pose.p[2] - TABLE_TOP_Z) < 0.005
    assert _tilt_deg(pose.q_wxyz) < 5.0
    assert np.linalg.norm(world.data.qvel[-6:]) < 0.02
    for ann in world.annotations_world():
        assert ann.center[2] - TABLE_TOP_Z >= 0.011


# A scripted top-down pick with the gripper actuator: a small IK places the
# TCP on the annotation, the servos follow straight-line waypoints, the hand
# squeezes and lifts. It checks the geometry and the contact settings, not the
# arm agent's planner.

def _top_down(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])


def _ik(model, p, R, q0):
    data = mujoco.MjData(model)
    data.qpos[:7] = q0
    site = model.site(franka.TCP_SITE).id
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for _ in range(200):
        mujoco.mj_kinematics(model, data)
        quat, er = np.zeros(4), np.zeros(3)
        mujoco.mju_mat2Quat(quat, (R @ data.site_xmat[site].reshape(3, 3).T).ravel())
        mujoco.mju_quat2Vel(er, quat, 1.0)
        e = np.concatenate([p - data.site_xpos[site], er])
        if np.linalg.norm(e[:3]) < 1e-5 and np.linalg.norm(e[3:]) < 1e-4:
            return data.qpos[:7].copy()
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jp, jr, site)
        J = np.vstack([jp, jr])[:, :7]
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e)
        data.qpos[:7] = np.clip(data.qpos[:7] + dq, franka.Q_LOWER, franka.Q_UPPER)
    return None


def _top_down_path(world, grasp):
    closing_yaw = np.arctan2(grasp.axis[1], grasp.axis[0]) + np.pi / 2
    center = np.asarray(grasp.center)
    for yaw in (closing_yaw, closing_yaw + np.pi):  # a parallel gripper is symmetric
        R = _top_down(yaw)
        above = _ik(world.model, center + [0, 0, 0.12], R, franka.HOME_Q)
        if above is None:
            continue
        path = [_ik(world.model, center + [0, 0, dz], R, above) for dz in np.linspace(0.12, 0.0, 7)]
        if all(q is not None for q in path):
            return path
    pytest.fail(f"no top-down IK for {grasp.label} at {np.round(center, 3)}")


def _follow(world, path, seconds_per_segment=0.15):
    steps = int(seconds_per_segment / world.model.opt.timestep)
    for q_from, q_to in zip(path[:-1], path[1:]):
        for i in range(steps):
            world.data.ctrl[:7] = q_from + (q_to - q_from) * min(1.0, (i + 1) / (0.8 * steps))
            world.step()


def scripted_pick(world, grasp_index: int) -> tuple[float, float]:
    """(lift of the object in m, finger opening on the object in m)."""
    path = _top_down_path(world, world.annotations_world()[grasp_index])
    world.set_arm(path[0], gripper_width_m=franka.GRIPPER_MAX_WIDTH_M)
    _follow(world, path)
    world.step(100)
    z0 = world.object_pose().p[2]
    world.data.ctrl[world.model.actuator(franka.GRIPPER_ACTUATOR).id] = 0.0
    world.step(400)
    width = float(world.data.qpos[7] + world.data.qpos[8])
    # Closed on the part, the squeeze is the gripper's force limit (Franka grasp() at 70 N).
    squeeze = -world.data.actuator_force[world.model.actuator(franka.GRIPPER_ACTUATOR).id]
    assert squeeze == pytest.approx(franka.GRIPPER_FORCE_N, rel=0.02)
    _follow(world, path[::-1])
    world.step(500)
    return world.object_pose().p[2] - z0, width


@pytest.mark.parametrize("name", object_names())
def test_a_top_down_pick_on_the_primary_annotation_lifts_the_object(world, name):
    world.reset(seed=3, object_name=name)
    lift, width = scripted_pick(world, 0)
    assert lift > 0.10
    # The pads closed on the part the annotation describes, not on air or on another part.
    assert width == pytest.approx(get_object(name).grasps[0].width_m, abs=0.004)


@pytest.mark.slow
@pytest.mark.parametrize("name", object_names())
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_annotation_is_pickable_top_down(world, name, seed):
    for index, ann in enumerate(get_object(name).grasps):
        world.reset(seed=seed, object_name=name)
        lift, width = scripted_pick(world, index)
        assert lift > 0.10, ann.label
        assert width == pytest.approx(ann.width_m, abs=0.004), ann.label
        assert world.model.body(OBJECT_BODY).id >= 0


def test_a_part_coloured_from_outside_the_palette_or_an_object_with_nothing_to_touch_is_refused():
    hold = (grasp("g", (0.0, 0.0, 0.01), 0.02, length_m=0.05),)
    with pytest.raises(ValueError, match=r"colours \['red'\] missing from its palette"):
        ObjectSpec(name="x", description="d", grasps=hold, palette={"blue": (0.0, 0.0, 1.0, 1.0)},
                   parts=(box("red", half=(0.01, 0.01, 0.01), pos=(0.0, 0.0, 0.01), mass=0.1),))
    with pytest.raises(ValueError, match="at least one part with mass"):
        ObjectSpec(name="x", description="d", grasps=hold, palette={"blue": (0.0, 0.0, 1.0, 1.0)},
                   parts=(box("blue", half=(0.01, 0.01, 0.01), pos=(0.0, 0.0, 0.01), mass=0.0),))


@pytest.mark.parametrize("name", object_names())
def test_the_footprint_covers_every_geom_of_the_built_object(name):
    # Scenes are placed by the footprint: it must hold all the object shows.
    obj = get_object(name)
    spec = mujoco.MjSpec()
    obj.build(spec.worldbody.add_body(name="o"), obj.palette)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lo, hi = obj.footprint_xy().min(axis=0), obj.footprint_xy().max(axis=0)
    for g in range(model.ngeom):
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        R = data.geom_xmat[g].reshape(3, 3)
        corners = (centre + np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half)
        xy = (corners @ R.T + data.geom_xpos[g])[:, :2]
        # A tilted capsule's bounding box sticks out of the capsule by up to (√2 − 1)·radius.
        slack = (np.sqrt(2) - 1) * model.geom_size[g, 0] if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        assert np.all(xy >= lo - slack - 1e-6) and np.all(xy <= hi + slack + 1e-6), g

"""Picks on the simulated cell, without the bus: every library object at its
annotated grasp, picks beside the object, the grasp checks and the geometry."""

from __future__ import annotations

import threading
import time

import mujoco
import numpy as np
import pytest

from arm_agent.deproject import DeprojectionError, deproject
from arm_agent.ik import wrap_angle
from arm_agent.objects import object_names
from arm_agent.pick_plan import PickConfig, grasp_height, plan_pick
from arm_agent.safety import GraspRefused, vet
from arm_agent.scene import OBJECT_BODY, TABLE_TOP_Z
from arm_agent.truth import camera_frame, object_extent, off_object_point
from arm_agent.workcell import Workcell, WorkcellConfig
from arm_agent.world import OBSERVE_Q
from shared.messages import replace
from shared.projection import camera_to_world
from tests.helpers.mesh_panda import write_mesh_panda
from tests.helpers.workcells import EXPECT, pick, ready_workcell, truth_grasp

def off_object_offset(workcell: Workcell) -> np.ndarray:
    """From the annotation to a table spot 5 cm clear of the object, across the grasp axis."""
    ann = workcell.world.annotations_world()[0]
    c, a = np.array(ann.center), np.array(ann.axis)
    across = np.array([-a[1], a[0], 0.0])
    for d in (across, -across, a[:2].tolist() + [0.0], [-a[0], -a[1], 0.0]):
        p = off_object_point(workcell.world.model, workcell.world.data, body=OBJECT_BODY, center_world=c, direction_world=d)
        p[2] = TABLE_TOP_Z + 0.001
        if not workcell.workspace.violation(p):
            return p - c
    raise AssertionError("no free table spot beside the object inside the workspace")


@pytest.mark.parametrize("name", object_names())
def test_pick_at_the_annotated_grasp_succeeds(name: str) -> None:
    workcell = ready_workcell(name, seed=0)
    grasp = truth_grasp(workcell)
    planned = workcell.plan_pick(vet(grasp, expect=EXPECT, workspace=workcell.workspace, arrived_wall_ns=time.time_ns()))
    _, q, _ = planned.plan.sampled(rate_hz=250.0)
    assert np.all(q >= workcell.limits.lower) and np.all(q <= workcell.limits.upper)  # every sample within Franka's ranges
    outcome = pick(workcell, grasp)
    assert outcome.success, f"{name}: {outcome.reason}"
    assert outcome.lift_height_m >= 0.08
    assert workcell.at_observe()  # released and back at the observe pose


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("name", object_names())
def test_pick_at_the_annotated_grasp_succeeds_on_more_seeds(name: str, seed: int) -> None:
    workcell = ready_workcell(name, seed=seed)
    outcome = pick(workcell, truth_grasp(workcell))
    assert outcome.success, f"{name} seed {seed}: {outcome.reason}"


@pytest.mark.parametrize("name", object_names())
def test_pick_beside_the_object_fails_and_says_so(name: str) -> None:
    workcell = ready_workcell(name, seed=0)
    outcome = pick(workcell, truth_grasp(workcell, offset_world=off_object_offset(workcell)))
    assert outcome.completed and not outcome.success
    assert "not lifted" in outcome.reason
    # The hand may brush a tall object on the way down, but nothing is carried.
    assert outcome.lift_height_m < PickConfig().success_lift_m


def test_stop_halts_the_arm_where_it_is() -> None:
    workcell = ready_workcell("bottle", seed=0)
    point = vet(truth_grasp(workcell), expect=EXPECT, workspace=workcell.workspace, arrived_wall_ns=time.time_ns())
    plan = workcell.plan_pick(point)
    stop = threading.Event()
    ticks = []

    def on_tick(segment: str) -> None:
        ticks.append(segment)
        if segment == "approach":
            stop.set()

    outcome = workcell.run_pick(plan, stop=stop, on_tick=on_tick)
    assert not outcome.completed and outcome.reason == "stopped"
    assert "close" not in ticks
    q_stop = workcell.sim.q()
    for _ in range(250):  # 1 s
        workcell.sim.step(2)
    q_rest = workcell.sim.q()
    # The servos brake from the speed the arm had: a short coast, then still.
    assert np.abs(q_rest - q_stop).max() < 0.03
    assert np.abs(q_rest - plan.q_grasp).max() > 0.05  # it did not go on to the grasp
    for _ in range(250):
        workcell.sim.step(2)
    np.testing.assert_allclose(workcell.sim.q(), q_rest, atol=1e-4)


def test_observe_pose_keeps_the_arm_out_of_the_overhead_view() -> None:
    workcell = Workcell(WorkcellConfig(object_name="mug", realtime=0))
    model, data = workcell.world.model, workcell.world.data
    np.testing.assert_allclose(workcell.sim.q(), OBSERVE_Q, atol=1e-3)
    with mujoco.Renderer(model, 120, 160) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera="overhead")
        seg = renderer.render()
    geoms = seg[..., 0][seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)]
    seen = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g]) for g in geoms}
    robot = {f"link{i}" for i in range(8)} | {"hand", "left_finger", "right_finger"}
    assert OBJECT_BODY in seen
    assert not seen & robot, f"the arm is in the overhead view: {seen & robot}"


def test_grasp_height_goes_below_the_point_but_never_into_the_table() -> None:
    cfg = PickConfig()
    assert grasp_height(0.10, table_z_m=0.0, config=cfg) == pytest.approx(0.10 - cfg.grasp_depth_m)
    assert grasp_height(0.05, table_z_m=0.0, config=cfg) == pytest.approx(0.025)  # the object's middle
    assert grasp_height(0.01, table_z_m=0.0, config=cfg) == pytest.approx(cfg.min_tcp_height_m)
    assert grasp_height(-0.004, table_z_m=0.0, config=cfg) == pytest.approx(cfg.min_tcp_height_m)


def test_start_outside_a_joint_range_is_refused_for_limits() -> None:
    workcell = ready_workcell("hammer", seed=0)
    point = deproject(truth_grasp(workcell))
    q_now = workcell.sim.q()
    q_now[5] = -0.1  # joint 6 below its −0.0175 rad bound
    with pytest.raises(GraspRefused) as info:
        plan_pick(point, ik=workcell.ik, planner=workcell.planner, q_now=q_now, width_now=0.08,
                  observe_q=workcell.observe_q(), table_z_m=TABLE_TOP_Z)
    assert info.value.check == "limits" and "joint6" in info.value.detail


def test_deprojection_agrees_with_the_world_and_turns_the_axis_into_a_closing_yaw() -> None:
    workcell = ready_workcell("screwdriver", seed=2)
    grasp = truth_grasp(workcell)
    ann = workcell.world.annotations_world()[0]
    point = deproject(grasp)
    np.testing.assert_allclose(point.p_world, grasp.p_world)
    # Without p_world, the pixel and depth give the same point.
    from_pixel = deproject(replace(grasp, p_world=(0.0, 0.0, 0.0), p_camera=(0.0, 0.0, 0.0)))
    np.testing.assert_allclose(from_pixel.p_world, grasp.p_world, atol=1e-6)
    axis_yaw = np.arctan2(ann.axis[1], ann.axis[0])
    assert abs(np.sin(point.axis_yaw_rad - axis_yaw)) < 1e-3  # same line, either direction
    assert abs(np.cos(wrap_angle(point.yaw_rad - point.axis_yaw_rad))) < 1e-9  # fingers close across it


def test_deprojection_refuses_a_point_that_does_not_match_its_frame() -> None:
    workcell = ready_workcell("mug", seed=0)
    grasp = truth_grasp(workcell)
    moved = tuple(np.array(grasp.p_world) + [0.05, 0.0, 0.0])
    with pytest.raises(DeprojectionError, match="does not match its frame"):
        deproject(replace(grasp, p_world=moved))
    with pytest.raises(DeprojectionError, match="invalid depth"):
        deproject(replace(grasp, depth_m=0.0))  # a negative depth is already a schema error
    with pytest.raises(DeprojectionError, match="no depth"):
        deproject(replace(grasp, depth_m=None))


def test_camera_frame_round_trip() -> None:
    workcell = ready_workcell("kettle", seed=0)
    frame = camera_frame(workcell.world.model, workcell.world.data, "overhead", stamp_ns=0)
    p_world = camera_to_world(np.array([0.1, -0.05, 0.9]), frame.T_world_camera)
    assert p_world[2] == pytest.approx(frame.T_world_camera.p[2] - 0.9)  # looking straight down
    corners = object_extent(workcell.world.model, workcell.world.data, OBJECT_BODY)
    assert corners[:, 2].min() > TABLE_TOP_Z - 0.005


@pytest.mark.parametrize("robot", ["bundled", "mesh"])
def test_hand_camera_observe_pose_looks_down_with_image_up_along_world_x(robot: str, tmp_path) -> None:
    # Joint 7 is half a turn from home there: a model that differs only by
    # rounding (a user's mesh model) must find the same pose.
    mjcf = str(write_mesh_panda(tmp_path)) if robot == "mesh" else None
    workcell = Workcell(WorkcellConfig(object_name="mug", realtime=0, robot_mjcf=mjcf))
    workcell.world.set_arm(workcell.observe_q("hand"), gripper_width_m=0.08)
    R = workcell.world.data.cam_xmat[workcell.world.model.camera("hand").id].reshape(3, 3)
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, 1.0], atol=1e-2)  # it looks along its −z: straight down
    np.testing.assert_allclose(R[:, 1], [1.0, 0.0, 0.0], atol=1e-2)  # image up is world +x


def test_realtime_paces_the_sim_to_the_wall_clock_and_zero_runs_free() -> None:
    for realtime in (1.0, 0.0):
        workcell = Workcell(WorkcellConfig(object_name="mug", realtime=realtime))
        run = workcell.run(workcell.planner.builder(workcell.sim.q(), 0.08).hold("wait", 0.3).build())
        if realtime:
            assert run.wall_s >= 0.95 * run.duration_s  # never ahead of the wall clock
        else:
            assert run.wall_s < 0.5 * run.duration_s  # as fast as the CPU allows

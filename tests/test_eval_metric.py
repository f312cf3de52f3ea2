"""The eval's metric: what an annotator who clicked the image and read the
depth would measure (a real MuJoCo render of library scenes)."""

from __future__ import annotations

import json
import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from arm_agent.truth import camera_frame
from arm_agent.world import World
from shared.annotations import PixelAnnotation, SceneHint, project_annotations
from shared.clients.metrics import grasp_errors, json_safe
from shared.messages import Intrinsics
from shared.projection import pixel_to_camera

K = Intrinsics(fx=600.0, fy=600.0, cx=320.0, cy=240.0)


def rendered(name: str, seed: int):
    world = World(seed=seed, object_name=name)
    frame = camera_frame(world.model, world.data, "overhead", stamp_ns=world.time_ns)
    with mujoco.Renderer(world.model, frame.height, frame.width) as renderer:
        renderer.enable_depth_rendering()
        renderer.update_scene(world.data, "overhead")
        depth = renderer.render().copy()
    return depth, frame, project_annotations(world.to_sim_model("test"), world.qpos, frame)


def test_a_grasp_on_the_annotated_surface_point_scores_zero():
    depth, frame, hint = rendered("mug", 3)
    a = hint.annotations[0]
    seen = float(depth[int(round(a.v - 0.5)), int(round(a.u - 0.5))])  # what the depth image says there
    assert a.surface_depth_m == pytest.approx(seen, abs=0.003)
    assert a.depth_m - a.surface_depth_m > 0.009  # the annotation's centre lies inside the handle
    on_surface = pixel_to_camera(a.u, a.v, seen, frame.intrinsics)
    e = grasp_errors(pixel=(a.u, a.v), angle_rad=a.angle_rad, p_camera=on_surface, hint=hint,
                     intrinsics=frame.intrinsics)
    assert e.pos_mm < 3.0 and e.nrmse_x100 == pytest.approx(0.0) and e.ori_deg == pytest.approx(0.0)
    assert e.pos_centre_mm > 9.0  # the former metric faulted that perfect grasp


def test_a_round_cap_has_no_axis_to_score():
    _, frame, hint = rendered("bottle", 1)
    cap = hint.annotations[0]
    assert cap.symmetric
    e = grasp_errors(pixel=(cap.u, cap.v), angle_rad=cap.angle_rad + 1.0, p_camera=None, hint=hint,
                     intrinsics=frame.intrinsics)
    assert e.ori_deg is None and e.pos_mm is None and e.nrmse_x100 == pytest.approx(0.0)


def test_the_closest_annotation_is_chosen_once_for_position_and_angle():
    a = PixelAnnotation(u=300.0, v=240.0, angle_rad=0.0, depth_m=0.82, surface_depth_m=0.8)
    b = PixelAnnotation(u=400.0, v=240.0, angle_rad=math.pi / 2, depth_m=0.82, surface_depth_m=0.8)
    hint = SceneHint(annotations=[a, b], object_diameter_px=200.0)
    near_a = pixel_to_camera(305.0, 240.0, 0.8, K)
    # Its axis is b's, but the grasp is at a: the angle is scored against a's axis.
    e = grasp_errors(pixel=(305.0, 240.0), angle_rad=math.pi / 2, p_camera=near_a, hint=hint, intrinsics=K)
    assert e.index == 0 and e.ori_deg == pytest.approx(90.0)
    assert e.pos_mm == pytest.approx(5 * 0.8 / 600 * 1000, rel=1e-6) and e.nrmse_x100 == pytest.approx(2.5)


def test_results_are_valid_json_without_nan():
    res = {"mean": float("nan"), "rows": [1.0, float("inf"), np.float64("nan")], "ok": np.float32(2.5)}
    text = json.dumps(json_safe(res), allow_nan=False)
    assert json.loads(text) == {"mean": None, "rows": [1.0, None, None], "ok": 2.5}

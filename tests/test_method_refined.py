"""The refined method, one switch at a time, on synthetic RGB-D scenes whose
answers are known: a table 0.80 m away, parts of known size and angle."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from reasoner_agent.method.config import MethodConfig
from reasoner_agent.method.geometry import aggregate, as_polygon
from reasoner_agent.method.pipeline import predict_grasp
from reasoner_agent.method.fingers import closure
from reasoner_agent.method.refined import place
from reasoner_agent.method.surface import SurfaceSettings, surface_at
from reasoner_agent.oracles.fakes.scripted import ScriptedOracle
from shared.messages import REFINEMENTS, GraspOptions, Intrinsics

K = Intrinsics(fx=600.0, fy=600.0, cx=319.5, cy=239.5)
TABLE_M = 0.80
PX_PER_M = K.fx / 0.78  # at the top of a 20 mm part
ALL = frozenset(REFINEMENTS)


def table() -> np.ndarray:
    return np.full((480, 640), TABLE_M, np.float32)


def bar(depth: np.ndarray, *, centre, angle_deg: float, length_m: float, width_m: float, height_m: float) -> None:
    """A box lying on the table, drawn into ``depth`` (its top at TABLE_M − height_m)."""
    size = (length_m * PX_PER_M, width_m * PX_PER_M)
    corners = cv2.boxPoints((centre, size, angle_deg))
    cv2.fillConvexPoly(depth, np.round(corners).astype(np.int32), TABLE_M - height_m)


def square(cu: float, cv: float, side: float) -> np.ndarray:
    h = side / 2
    return as_polygon([(cu - h, cv - h), (cu + h, cv - h), (cu + h, cv + h), (cu - h, cv + h)])


def placed(depth, pixel, angle_deg, refinements):
    return place(depth, pixel, math.radians(angle_deg), focal_px=K.fx, refinements=frozenset(refinements),
                 config=MethodConfig())


def axis_gap_deg(a_rad: float, b_deg: float) -> float:
    d = abs((math.degrees(a_rad) - b_deg) % 180.0)
    return min(d, 180.0 - d)


def test_cell_weights_let_fine_cells_outweigh_a_coarse_one():
    masks = [square(100, 100, 200), square(300, 300, 20), square(304, 300, 20)]
    plain = aggregate(masks, iou_threshold=0.4)
    weighted = aggregate(masks, iou_threshold=0.4, weighted=True)
    assert plain.pixel[0] < 260  # the coarse cell drags the paper's mean a fifth of the way
    assert math.hypot(weighted.pixel[0] - 302, weighted.pixel[1] - 300) < 5


def test_surface_axis_reads_the_part_not_the_picks():
    depth = table()
    bar(depth, centre=(320, 240), angle_deg=30, length_m=0.2, width_m=0.025, height_m=0.02)
    on = placed(depth, (320, 240), 0.0, {"surface_axis"})
    off = placed(depth, (320, 240), 0.0, ALL - {"surface_axis"})
    assert axis_gap_deg(on.angle_rad, 30) < 2 and axis_gap_deg(off.angle_rad, 0) < 1e-6


def test_centre_across_moves_the_point_to_the_middle_of_the_part():
    depth = table()
    bar(depth, centre=(320, 240), angle_deg=0, length_m=0.2, width_m=0.03, height_m=0.02)
    off_centre = (320.0, 233.0)  # 7 px from the middle, across a part 23 px wide
    assert abs(placed(depth, off_centre, 0.0, {"centre_across"}).pixel[1] - 240) <= 1
    assert placed(depth, off_centre, 0.0, set()).pixel == off_centre


def test_depth_on_part_keeps_a_point_on_the_part_and_moves_one_off_it():
    depth = table()
    bar(depth, centre=(300, 240), angle_deg=0, length_m=0.12, width_m=0.02, height_m=0.02)  # a handle
    cv2.circle(depth, (345, 240), 18, TABLE_M - 0.09, -1)  # a tall body next to it (a mug's rim)
    handle_point = (300.0, 240.0)
    kept = placed(depth, handle_point, 0.0, {"depth_on_part"})
    climbed = placed(depth, handle_point, 0.0, set())  # the paper's refinement goes up to the rim
    assert kept.pixel == handle_point and kept.depth_m == pytest.approx(TABLE_M - 0.02)
    assert climbed.depth_m == pytest.approx(TABLE_M - 0.09)
    moved = placed(depth, (300.0, 262.0), 0.0, {"depth_on_part"})  # on the table beside the handle
    assert moved.depth_m == pytest.approx(TABLE_M - 0.02) and abs(moved.pixel[1] - 240) < 10
    assert "no part" in moved.note


def test_gripper_width_turns_the_axis_when_the_hand_fits_the_other_way():
    depth = table()
    bar(depth, centre=(320, 240), angle_deg=0, length_m=0.06, width_m=0.1, height_m=0.05)  # 60 mm by 100 mm
    # Axis along u: the fingers would close across v, on 100 mm.
    turned = placed(depth, (320, 240), 0.0, {"gripper_width"})
    assert turned.error == "" and axis_gap_deg(turned.angle_rad, 90) < 1e-6
    assert turned.width_m == pytest.approx(0.06, abs=0.004) and "turned" in turned.note
    assert placed(depth, (320, 240), 0.0, set()).width_m is None  # no rule, no measure


def test_gripper_width_refuses_a_part_wider_than_the_hand_both_ways():
    depth = table()
    bar(depth, centre=(320, 240), angle_deg=0, length_m=0.11, width_m=0.1, height_m=0.05)
    refused = placed(depth, (320, 240), 0.0, {"gripper_width"})
    assert "no grasp the hand can close" in refused.error and "72 mm" in refused.error


def test_gripper_width_counts_only_what_lies_between_the_fingers():
    depth = table()
    cv2.circle(depth, (320, 240), 60, TABLE_M - 0.06, -1)  # a kettle's body, 50+ mm under its handle
    bar(depth, centre=(320, 240), angle_deg=0, length_m=0.1, width_m=0.018, height_m=0.115)
    ok = placed(depth, (320, 240), 0.0, {"gripper_width"})
    assert ok.error == "" and ok.width_m == pytest.approx(0.018, abs=0.004)


def dish(depth: np.ndarray, *, centre, radius_m: float, rim_m: float, floor_m: float, slope_m: float) -> None:
    """A bowl or plate: a rim ``rim_m`` high round its edge (8 mm wide), an
    inner slope ``slope_m`` wide down to a floor ``floor_m`` above the table."""
    vv, uu = np.mgrid[:depth.shape[0], :depth.shape[1]]
    r = np.hypot(uu - centre[0], vv - centre[1]) / PX_PER_M
    inner = radius_m - 0.008
    height = np.where(r >= inner, rim_m, floor_m + (rim_m - floor_m) * np.clip((r - (inner - slope_m)) / slope_m, 0, 1))
    depth[r <= radius_m] = (TABLE_M - height)[r <= radius_m]


def test_gripper_width_takes_a_bowl_by_its_rim_wall_not_the_whole_ring():
    # A bowl 110 mm across, rim 50 mm high, floor 6 mm: the picks' point on the
    # inner slope (32 mm high), axis along the rim, fingers closing radially.
    depth = table()
    dish(depth, centre=(320, 240), radius_m=0.055, rim_m=0.05, floor_m=0.006, slope_m=0.017)
    at = (320 + 0.040 * PX_PER_M, 240.0)
    rim = placed(depth, at, 90.0, {"depth_on_part", "gripper_width"})
    # The floor lies below the fingertips of a grasp on the rim: only the wall is between the fingers.
    assert rim.error == "" and "turned" not in rim.note and axis_gap_deg(rim.angle_rad, 90) < 1e-6
    assert 0.012 < rim.width_m < 0.04
    assert rim.depth_m == pytest.approx(TABLE_M - 0.05, abs=0.002)  # the rim's top: the arm's height starts there
    # Lower on the slope (18 mm high, 32 mm under the rim): still above the tips of a grasp on the rim.
    low = placed(depth, (320 + 0.0345 * PX_PER_M, 240.0), 90.0, {"depth_on_part", "gripper_width"})
    assert low.error == "" and "turned" not in low.note and low.depth_m == pytest.approx(TABLE_M - 0.05, abs=0.002)


def test_gripper_width_counts_a_plate_whole_when_its_floor_is_above_the_fingertips():
    # A plate 140 mm across, rim 19 mm high, floor 7 mm: the fingertips would
    # go down to 3 mm, so the whole plate is between them across the rim.
    depth = table()
    dish(depth, centre=(320, 240), radius_m=0.07, rim_m=0.019, floor_m=0.007, slope_m=0.03)
    surface = surface_at(depth, (320 + 0.066 * PX_PER_M, 240.0), focal_px=K.fx, settings=SurfaceSettings())
    across = closure(surface, surface.point, math.radians(90.0))
    assert across.width_m > 0.1 and across.tips_m > TABLE_M - 0.007
    # Along the rim a chord near the edge is short, but the pads' inner edge lies over a longer one: no grasp.
    assert "no grasp the hand can close" in placed(depth, surface.point, 90.0, {"depth_on_part", "gripper_width"}).error
    bowl = table()
    dish(bowl, centre=(320, 240), radius_m=0.07, rim_m=0.05, floor_m=0.007, slope_m=0.03)
    surface = surface_at(bowl, (320 + 0.066 * PX_PER_M, 240.0), focal_px=K.fx, settings=SurfaceSettings())
    assert closure(surface, surface.point, math.radians(90.0)).width_m < 0.04  # as deep as a bowl: the wall only


TILT_DEG = 35.0


def tilted_handle_scene():
    rgb = np.full((480, 640, 3), 120, np.uint8)
    depth = table()
    bar(depth, centre=(320, 240), angle_deg=TILT_DEG, length_m=0.25, width_m=0.025, height_m=0.025)
    t = math.radians(TILT_DEG)
    points = [(320 + s * math.cos(t), 240 + s * math.sin(t)) for s in (0, 70, -70, 40, -40, 20, -20, 45, -45)]
    return rgb, depth, points


def test_tight_orientation_crops_the_orientation_round_closer():
    rgb, depth, points = tilted_handle_scene()

    def orientation_cell_area(refinements):
        r = predict_grasp(rgb, oracle=ScriptedOracle.aiming_at(points), depth=depth, intrinsics=K,
                          options=GraspOptions(method="refined", refinements=sorted(refinements)))
        cells = [as_polygon(p.polygon) for p in r.picks if p.round == "orientation"]
        assert cells and r.stopped_early
        return np.mean([cv2.contourArea(c) for c in cells])

    assert orientation_cell_area({"tight_orientation"}) < 0.8 * orientation_cell_area(set())


def test_refined_beats_the_paper_on_a_tilted_handle_and_paper_mode_is_untouched():
    rgb, depth, points = tilted_handle_scene()
    paper = predict_grasp(rgb, oracle=ScriptedOracle.aiming_at(points), depth=depth, intrinsics=K)
    same = predict_grasp(rgb, oracle=ScriptedOracle.aiming_at(points), depth=depth, intrinsics=K,
                         options=GraspOptions(method="paper"))
    refined = predict_grasp(rgb, oracle=ScriptedOracle.aiming_at(points), depth=depth, intrinsics=K,
                            options=GraspOptions(method="refined"))
    assert (paper.pixel, paper.angle_rad, paper.refined_pixel) == (same.pixel, same.angle_rad, same.refined_pixel)
    assert paper.width_m is None and refined.width_m == pytest.approx(0.025, abs=0.005)
    assert axis_gap_deg(refined.angle_rad, TILT_DEG) < 2
    assert axis_gap_deg(refined.angle_rad, TILT_DEG) <= axis_gap_deg(paper.angle_rad, TILT_DEG)

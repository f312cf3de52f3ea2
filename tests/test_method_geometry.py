"""Masks, IoU, aggregation and the PCA angle against hand-computed values."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from reasoner_agent.method.geometry import (
    aggregate, as_polygon, clip_to_image, iou, masks_axis, polygon_area, polygon_centre, principal_angle,
)
from shared.projection import wrap_half_turn
from tests.helpers.polygons import rect


def closed_form_angle(points):
    # Principal axis of a 2x2 covariance: θ = ½·atan2(2·c_xy, c_xx − c_yy), independent of eigh.
    p = np.asarray(points, dtype=np.float64)
    d = p - p.mean(axis=0)
    cxx, cyy, cxy = (d[:, 0] ** 2).mean(), (d[:, 1] ** 2).mean(), (d[:, 0] * d[:, 1]).mean()
    return wrap_half_turn(0.5 * math.atan2(2 * cxy, cxx - cyy))


def test_area_centre_and_iou_of_rectangles():
    a, b = rect(0, 0, 10, 10), rect(5, 0, 15, 10)
    assert polygon_area(a) == pytest.approx(100.0)
    assert polygon_centre(b) == pytest.approx([10.0, 5.0])
    assert iou(a, b) == pytest.approx(50.0 / 150.0)
    assert iou(a, rect(20, 20, 30, 30)) == 0.0
    assert iou(a, rect(10, 0, 20, 10)) == 0.0  # touching edges share no area


def test_iou_of_rotated_squares_matches_a_fine_raster():
    square = np.array([(-20, -20), (20, -20), (20, 20), (-20, 20)], dtype=np.float64)
    turn = np.array([[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]])
    a = as_polygon(square @ turn.T + (100, 100))
    b = as_polygon(square + (112, 95))
    scale = 16  # raster at 1/16 px
    fills = []
    for poly in (a, b):
        canvas = np.zeros((200 * scale, 200 * scale), np.uint8)
        cv2.fillConvexPoly(canvas, np.round(poly * scale).astype(np.int32), 1)
        fills.append(canvas.astype(bool))
    raster = (fills[0] & fills[1]).sum() / (fills[0] | fills[1]).sum()
    assert iou(a, b) == pytest.approx(raster, abs=0.003)


def test_aggregate_adds_intersections_above_gamma_and_takes_the_centroid():
    a, b, c = rect(0, 0, 10, 10), rect(2, 0, 12, 10), rect(20, 10, 30, 20)  # IoU(a, b) = 80/120
    agg = aggregate([a, b, c], iou_threshold=0.4)
    assert len(agg.intersections) == 1
    assert polygon_centre(agg.intersections[0]) == pytest.approx([6.0, 5.0])
    centres = [(5, 5), (7, 5), (25, 15), (6, 5)]
    assert agg.pixel == pytest.approx((43 / 4, 30 / 4))
    assert agg.angle_rad == pytest.approx(closed_form_angle(centres), abs=1e-9)
    assert aggregate([a, b, c], iou_threshold=0.7).intersections == ()  # 0.667 is not > 0.7


def test_intersections_are_taken_between_selected_masks_only():
    same = [rect(0, 0, 10, 10)] * 3  # three pairs, each IoU 1
    agg = aggregate(same, iou_threshold=0.4)
    assert len(agg.intersections) == 3 and len(agg.centres) == 6


@pytest.mark.parametrize("deg", [0.0, 30.0, -60.0, 89.0, 100.0, -90.0, 135.0])
def test_principal_angle_is_an_axis_in_half_turn_range(deg):
    t = math.radians(deg)
    points = np.array([(50 + s * math.cos(t), 40 + s * math.sin(t)) for s in (-30, -10, 0, 15, 30)])
    got = principal_angle(points)
    want = (deg + 90.0) % 180.0 - 90.0
    assert -math.pi / 2 <= got < math.pi / 2
    assert math.degrees(got) == pytest.approx(want, abs=1e-6)


def test_coinciding_centres_fall_back_to_the_masks_shape():
    flat, tall = rect(0, 0, 40, 10), rect(0, 0, 10, 40)
    assert principal_angle(np.array([(5.0, 5.0), (5.0, 5.0)])) is None
    agg = aggregate([flat, flat], iou_threshold=0.4)
    assert agg.angle_source == "masks" and agg.angle_rad == pytest.approx(0.0, abs=1e-9)
    assert masks_axis([tall]) == pytest.approx(-math.pi / 2)
    square = aggregate([rect(0, 0, 10, 10)], iou_threshold=0.4)
    assert square.angle_rad is None and square.angle_source == "none"


def test_clip_to_image_cuts_cells_that_leave_the_frame():
    inside = rect(0, 0, 10, 10)
    assert clip_to_image(inside, 20, 20) is inside
    cut = clip_to_image(rect(10, 10, 30, 30), 20, 20)
    assert polygon_area(cut) == pytest.approx(9.5 * 9.5)
    assert clip_to_image(rect(30, 30, 40, 40), 20, 20) is None

"""Depth refinement r(z) = f·r_ee / z over w samples, holes, deprojection."""

from __future__ import annotations

import numpy as np
import pytest

from reasoner_agent.method.depth import deproject, depth_at, refine
from shared.messages import Intrinsics

F, R_EE, W = 600.0, 0.04, 10  # with z_p = 0.8: r(z_j) = 600·0.04 / (j·0.08) = 300 / j px


def table(value=0.8, shape=(480, 640)):
    return np.full(shape, value, np.float32)


def with_handle(column: int) -> np.ndarray:
    depth = table()
    depth[:, column:column + 6] = 0.7  # layer j = ceil(0.7·10/0.8) = 9, circle r = 300/9 = 33.3 px
    return depth


def test_a_nearby_surface_pulls_the_grasp_onto_it():
    out = refine(with_handle(350), (320.0, 240.0), focal_px=F, r_ee_m=R_EE, samples=W)
    assert out.refined and out.z_p_m == pytest.approx(0.8)
    assert out.pixel == (350.0, 240.0) and out.depth_m == pytest.approx(0.7)  # nearest pixel of the handle
    assert out.clearance_px == pytest.approx(F * R_EE / 0.7, rel=1e-6)


def test_layered_circles_ignore_surfaces_beyond_their_own_radius():
    far = with_handle(355)  # 35 px away > 33.3 px: outside S_9
    layered = refine(far, (320.0, 240.0), focal_px=F, r_ee_m=R_EE, samples=W)
    assert layered.pixel == (320.0, 240.0) and layered.depth_m == pytest.approx(0.8)
    literal = refine(far, (320.0, 240.0), focal_px=F, r_ee_m=R_EE, samples=W, mode="literal")
    assert literal.pixel == (355.0, 240.0) and literal.depth_m == pytest.approx(0.7)  # S_1 has r = 300 px


def test_a_closer_layer_reaches_farther():
    depth = table()
    depth[240, 400] = 0.3  # layer j = ceil(3.75) = 4: r = 75 px, the pixel is 80 px away
    assert refine(depth, (320.0, 240.0), focal_px=F, r_ee_m=R_EE, samples=W).pixel == (320.0, 240.0)
    depth[240, 390] = 0.3  # 70 px away: inside S_4
    out = refine(depth, (320.0, 240.0), focal_px=F, r_ee_m=R_EE, samples=W)
    assert out.pixel == (390.0, 240.0) and out.depth_m == pytest.approx(0.3)


def test_holes_at_the_grasp_pixel_take_the_neighbourhood():
    depth = table()
    depth[230:251, 310:331] = 0.0
    depth[240, 320] = np.nan
    depth[228, 320] = 0.9  # the valid ring around the hole: 0.8 but for this
    assert depth_at(depth, (320.0, 240.0), search_px=12) == pytest.approx(0.8)
    out = refine(depth, (320.0, 240.0), focal_px=F, r_ee_m=R_EE, samples=W, search_px=12)
    assert out.refined and out.z_p_m == pytest.approx(0.8) and out.depth_m == pytest.approx(0.8)
    assert 229.0 <= out.pixel[1] <= 251.0  # a valid pixel at the hole's edge, nearest the grasp


@pytest.mark.parametrize("fill", [0.0, np.nan, np.inf])
def test_a_depth_map_without_readings_never_crashes(fill):
    out = refine(table(fill), (10.0, 470.0), focal_px=F, r_ee_m=R_EE, samples=W)
    assert not out.refined and out.depth_m == 0.0 and "no valid depth" in out.note


def test_ties_on_a_flat_top_keep_the_pixel_nearest_the_grasp():
    depth = table()
    depth[200:280, 280:360] = 0.6  # flat top, p̄ inside it
    out = refine(depth, (333.0, 251.0), focal_px=F, r_ee_m=R_EE, samples=W)
    assert out.pixel == (333.0, 251.0)


def test_deprojection_opencv_convention():
    k = Intrinsics(fx=600.0, fy=500.0, cx=320.0, cy=240.0)
    assert deproject((380.0, 190.0), 1.2, k) == pytest.approx((0.12, -0.12, 1.2))

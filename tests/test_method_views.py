"""Tiling: grid schedule, views (crop, rotation) and the labelled grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reasoner_agent.method.grids import grid_schedule
from reasoner_agent.method.tiling import draw_grid, grid_layer
from reasoner_agent.method.views import Region, cells_in_original, identity_view, make_view, warp


def test_default_schedule_is_distinct_coarse_to_fine_and_seeded():
    grids = grid_schedule(iterations=6, extra=3, seed=0)
    assert len(grids) == 9 and len(set(grids)) == 9
    assert all(3 <= c <= 9 and 3 <= r <= 9 for c, r in grids)
    first = grids[:6]
    assert len({c for c, _ in first}) == 6 and len({r for _, r in first}) == 6  # no side count repeats
    assert [c for c, _ in first] == sorted(c for c, _ in first)
    assert [r for _, r in first] == sorted(r for _, r in first)
    assert grid_schedule(iterations=6, extra=3, seed=0) == grids
    assert any(grid_schedule(iterations=6, extra=3, seed=s) != grids for s in range(1, 6))
    assert len(set(grid_schedule(iterations=49, seed=3))) == 49


def test_explicit_grids_come_first_without_repeats():
    grids = grid_schedule(iterations=4, extra=1, explicit=[(9, 3), (9, 3), (4, 4)])
    assert grids[:2] == [(9, 3), (4, 4)] and len(set(grids)) == 5


def test_identity_cells_cut_the_image_row_major():
    cells = cells_in_original(identity_view(640, 480), 3, 4)
    assert cells.shape == (12, 4, 2)
    # cell 5 = row 1, column 2: u in [2·640/3, 640], v in [120, 240] (edges at −0.5)
    assert cells[5] == pytest.approx(np.array([(1280 / 3 - 0.5, 119.5), (639.5, 119.5), (639.5, 239.5),
                                               (1280 / 3 - 0.5, 239.5)]))


def test_crop_view_maps_its_cells_onto_the_crop():
    crop = Region(cu=300.0, cv=200.0, width=120.0, height=120.0)
    spec = make_view(crop, target_side=480.0, max_zoom=4.0)
    assert (spec.width, spec.height) == (480, 480)
    cells = cells_in_original(spec, 4, 4)
    assert cells[:, :, 0].min() == pytest.approx(240.0) and cells[:, :, 0].max() == pytest.approx(360.0)
    assert cells[:, :, 1].min() == pytest.approx(140.0) and cells[:, :, 1].max() == pytest.approx(260.0)


def test_warp_puts_an_original_pixel_where_the_affine_says():
    image = np.zeros((100, 160, 3), np.uint8)
    image[40, 70] = 255
    # ×2 about (70.25, 40.25): the pixel lands on (39, 39), a whole view pixel
    spec = make_view(Region(cu=70.25, cv=40.25, width=40.0, height=40.0), target_side=80.0, max_zoom=2.0)
    view = warp(image, spec)
    u, v = spec.view_from_original @ np.array([70.0, 40.0, 1.0])
    peak = np.unravel_index(np.argmax(view[..., 0]), view.shape[:2])
    assert (peak[1], peak[0]) == (round(u), round(v))


@pytest.mark.parametrize("deg", [30.0, -50.0, 80.0])
def test_rotated_view_aligns_the_axis_and_turns_cells_back(deg):
    alpha = math.radians(deg)
    spec = make_view(Region.full(640, 480), angle_rad=alpha, target_side=640.0, max_zoom=4.0)
    linear = spec.view_from_original[:, :2]
    axis_in_view = linear @ np.array([math.cos(alpha), math.sin(alpha)])
    assert axis_in_view[1] == pytest.approx(0.0, abs=1e-9) and axis_in_view[0] > 0
    corners = cells_in_original(spec, 5, 4)[7]
    top_edge = corners[1] - corners[0]
    assert math.degrees(math.atan2(top_edge[1], top_edge[0])) == pytest.approx(deg)
    # the turned view holds the whole original: its four corners map inside the view
    for u, v in Region.full(640, 480).corners():
        x, y = spec.view_from_original @ np.array([u, v, 1.0])
        assert -0.51 <= x <= spec.width - 0.49 and -0.51 <= y <= spec.height - 0.49


def test_labelled_grid_writes_each_number_inside_its_cell_and_leaves_raw_alone():
    raw = np.zeros((240, 300, 3), np.uint8)
    image = draw_grid(raw, 3, 2)
    assert raw.max() == 0 and image.shape == raw.shape
    white = image[..., 0] == 255
    for cell in range(6):
        row, col = divmod(cell, 3)
        inner = white[row * 120 + 5:(row + 1) * 120 - 5, col * 100 + 5:(col + 1) * 100 - 5]
        assert inner.sum() > 20, f"cell {cell} has no label"
    assert grid_layer(300, 240, 3, 2) is grid_layer(300, 240, 3, 2)  # rendered once
    lines = image[:100, 99:101, 0]  # above the first horizontal line
    assert (lines[:, 0] == 128).all() and (lines[:, 1] == 0).all()  # half-transparent light + dark line

"""The early-stop criterion and the crop bounds, by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reasoner_agent.method.stopping import converged, crop_region, union_diameter
from tests.helpers.polygons import rect

CELLS = [rect(100, 100, 200, 180), rect(150, 120, 250, 200), rect(120, 90, 220, 150)]


def test_criterion_is_max_distance_to_centroid_below_rho_d():
    centres = np.array([(0.0, 0.0), (10.0, 0.0), (5.0, 0.0)])  # centroid (5, 0), max distance 5
    assert converged(centres, rho=0.3, diagonal=5.0 / 0.3 + 1e-6)
    assert not converged(centres, rho=0.3, diagonal=5.0 / 0.3)  # strict inequality
    assert not converged(np.array([(3.0, 4.0)]), rho=0.3, diagonal=100.0)  # one centre proves nothing


def test_crop_is_a_square_of_the_unions_diameter_about_its_box():
    # Farthest corners: (100, 100) of the first and (250, 200) of the second.
    assert union_diameter(CELLS) == pytest.approx(math.hypot(150, 100))
    crop = crop_region(CELLS, width=640, height=480, min_side=24.0)
    assert (crop.cu, crop.cv) == pytest.approx((175.0, 145.0))  # box [100, 250] x [90, 200]
    assert crop.width == pytest.approx(math.hypot(150, 100)) and crop.height == crop.width
    lo, hi = crop.corners().min(axis=0), crop.corners().max(axis=0)
    for cell in CELLS:  # every selected cell lies inside the crop
        assert (cell.min(axis=0) >= lo - 1e-6).all() and (cell.max(axis=0) <= hi + 1e-6).all()


def test_crop_is_shifted_into_the_image_and_cut_to_it():
    corner = [rect(-0.5, -0.5, 59.5, 39.5), rect(-0.5, -0.5, 39.5, 59.5)]
    crop = crop_region(corner, width=640, height=480, min_side=24.0)
    side = math.hypot(60, 60)  # (−0.5, 39.5)…: farthest corners (59.5, −0.5)–(−0.5, 59.5)
    assert crop.width == pytest.approx(side)
    assert crop.cu - crop.width / 2 == pytest.approx(-0.5) and crop.cv - crop.height / 2 == pytest.approx(-0.5)
    tall = [rect(10, -0.5, 60, 479.5), rect(40, -0.5, 90, 479.5)]
    cut = crop_region(tall, width=640, height=480, min_side=24.0)
    assert cut.height == pytest.approx(480.0) and cut.cv == pytest.approx(239.5)
    assert cut.width == pytest.approx(math.hypot(80, 480))


def test_tiny_unions_get_the_minimum_side():
    crop = crop_region([rect(10, 10, 12, 12)] * 2, width=640, height=480, min_side=24.0)
    assert crop.width == crop.height == pytest.approx(24.0)

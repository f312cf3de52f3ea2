"""The geometric oracle on real photographs that packages ship, RGB only, against our hand annotations
(``tests/data/photos.json``): a grasp inside the region of an annotated grasp point where there is an object,
"no object" where there is none; and on renders of the scanned library on a textured table. The figures:
``bench/bench_photos.py``."""

from __future__ import annotations

import math

import pytest

from arm_agent.objects import scanned
from reasoner_agent.method.pipeline import predict_grasp
from reasoner_agent.oracles.geometric.oracle import GeometricOracle
from shared.messages import GraspOptions
from reasoner_agent.oracles.geometric.segmentation import SegmentationConfig
from reasoner_agent.oracles.geometric.shape import analyse
from tests.helpers.photos import draw, load, missing, photos, render_scanned, score

# Where the oracle is known to miss, and why; strict: a photo that starts passing must leave this list.
MISSES = {
    ("coffee", "paper"): "the handle lies inside the saucer's outline: cup, saucer and spoon are one shape",
    ("coffee", "refined"): "the handle lies inside the saucer's outline: cup, saucer and spoon are one shape",
    ("aloe", "refined"): "a leaf hanging over the pot's rim is taken for its handle",
}


def cases() -> list:
    return [pytest.param(photo, method, id=f"{photo.name}-{method}",
                         marks=[pytest.mark.xfail(strict=True, reason=MISSES[photo.name, method])]
                         if (photo.name, method) in MISSES else [])
            for photo in photos() for method in ("paper", "refined")]


@pytest.mark.parametrize("photo,method", cases())
def test_the_geometric_oracle_on_a_real_photograph(photo, method):
    if missing(photo):
        pytest.skip(missing(photo))
    result = predict_grasp(load(photo), oracle=GeometricOracle(), options=GraspOptions(method=method))
    if not photo.has_object:
        assert result.status == "no_object", (result.status, result.pixel)
        assert result.queries == 0
        return
    assert result.ok, result.error
    s = score(photo, result.pixel, result.angle_deg)
    assert s.inside, f"{s.error_px:.0f} px from the {s.label}"


def test_the_annotations_fit_their_photos():
    available = [p for p in photos() if not missing(p)]
    if not available:
        pytest.skip(missing(photos()[0]))
    for photo in available:
        rgb = load(photo)  # raises when the photo's size is not the annotated one
        for g in photo.grasps:
            assert 0 <= g.u < photo.size[0] and 0 <= g.v < photo.size[1] and g.radius_px > 0, (photo.name, g)
        assert (draw(photo, rgb) != rgb).any() == bool(photo.grasps)
    assert {p.has_object for p in photos()} == {True, False}


def test_scoring_picks_the_nearest_point_and_folds_the_axis():
    stuff = next(p for p in photos() if p.name == "stuff")
    lighter = next(g for g in stuff.grasps if g.label == "lighter")
    s = score(stuff, (lighter.u + 3.0, lighter.v + 4.0), -85.0)  # 5 px off, axis 5° off across the fold
    assert s.label == "lighter" and s.error_px == pytest.approx(5.0) and s.inside
    assert s.axis_error_deg == pytest.approx(5.0) and s.nrmse == pytest.approx(5.0 / 800.0)
    far = score(stuff, (600.0, 460.0), 0.0)
    assert not far.inside and far.error_px > 100


@pytest.mark.skipif(not scanned.names(), reason=scanned.INSTALL_HINT)
@pytest.mark.parametrize("name", ["libero:red_coffee_mug", "libero:frying_pan"])
def test_a_scanned_object_on_a_textured_table_is_grasped_by_its_handle_from_colour_alone(name):
    rgb, annotations = render_scanned(name, seed=0)
    shape = analyse(rgb, None, SegmentationConfig())
    assert shape.source == "texture" and shape.handle is not None
    result = predict_grasp(rgb, oracle=GeometricOracle(), options=GraspOptions(method="refined"))
    handle = next(a for a in annotations if a.label == "handle")
    assert result.ok and math.hypot(handle.u - result.pixel[0], handle.v - result.pixel[1]) < 15.0

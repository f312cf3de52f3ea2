"""The refined method's ``depth_filter`` against a real sensor's depth (noise ∝ z², holes, misregistration):
on a rendered realistic frame its depth at an annotated point is the surface's, where the paper's least
depth lies in front of it; on synthetic maps the median smooths noise, fills holes, keeps edges and leaves
a quiet map as it is."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math

import numpy as np
import pytest

from arm_agent.objects import object_names
from arm_agent.truth import camera_frame
from arm_agent.world import World, WorldConfig
from camera_agent.render import RenderConfig, SceneRenderer, load_model
from camera_agent.sensor import SensorConfig, apply_sensor
from reasoner_agent.method import depth as depth_refinement
from reasoner_agent.method.config import MethodConfig
from reasoner_agent.method.refined import place
from reasoner_agent.method.sensor_depth import filtered
from reasoner_agent.oracles.geometric.segmentation import SegmentationConfig, find_object, resize_to, work_scale
from shared.annotations import project_annotations
from shared.messages import REFINEMENTS

ALL = frozenset(REFINEMENTS)
CONFIG = MethodConfig()


def rendered(name: str, seed: int, *, room: str = "plain"):
    """(render, realistic rgb, realistic depth, focal px, first annotation) of a library scene."""
    world = World(WorldConfig(room=room), seed=seed, object_name=name)
    sim = world.to_sim_model("test")
    with SceneRenderer(load_model(sim.mjcf, assets=sim.assets), RenderConfig(camera="overhead")) as renderer:
        renderer.set_state(world.qpos)
        view = renderer.render()
    rgb, depth = apply_sensor(view.rgb, view.depth_m, config=SensorConfig(kind="realistic"), stamp_ns=world.time_ns)
    frame = camera_frame(world.model, world.data, "overhead", stamp_ns=world.time_ns)
    return view, rgb, depth, frame.intrinsics.fx, project_annotations(sim, world.qpos, frame).annotations[0]


@pytest.mark.parametrize("name", ["wrench", "stapler"])
def test_on_a_realistic_frame_the_filtered_depth_is_the_surface_and_the_least_depth_is_in_front(name):
    _, _, depth, focal, a = rendered(name, 5000 + object_names().index(name))
    pixel = (a.u - 0.5, a.v - 0.5)  # annotations count pixel edges, the depth steps pixel centres
    paper = depth_refinement.refine(depth, pixel, focal_px=focal, r_ee_m=CONFIG.r_ee_m, samples=CONFIG.depth_samples,
                                    tie_m=CONFIG.depth_tie_m, search_px=CONFIG.hole_search_px)
    assert paper.depth_m < a.surface_depth_m - 0.006  # the noise's least depth, in front of the handle
    placed = place(depth, pixel, a.angle_rad, focal_px=focal, refinements=ALL, config=CONFIG)
    assert not placed.error
    assert placed.depth_m == pytest.approx(a.surface_depth_m, abs=0.003)
    assert math.dist(placed.pixel, pixel) < 6.0


def test_the_median_smooths_noise_fills_holes_and_keeps_a_step():
    rng = np.random.default_rng(1)
    depth = np.full((120, 160), 0.95, np.float32)
    depth[:, 80:] = 0.93  # a 2 cm step at column 80
    noisy = depth + rng.normal(0.0, 0.0045, depth.shape).astype(np.float32)
    noisy[rng.random(depth.shape) < 0.3] = 0.0  # holes (dark surface, dropout)
    out = filtered(noisy, (80, 60), half_px=40)
    inside = out[25:95, 45:75]
    assert (inside > 0).all() and float(np.std(inside)) < 0.0012  # a quarter of the 4.5 mm noise, no holes
    # The step stays between columns 79 and 80 (a mean filter would spread it over 7 columns).
    assert (out[25:95, 79] > 0.94).mean() > 0.8 and (out[25:95, 80] < 0.94).mean() > 0.8
    assert np.abs(out[25:95, 76] - 0.95).max() < 0.0035 and np.abs(out[25:95, 83] - 0.93).max() < 0.0035
    assert np.array_equal(out[:, 125:], noisy[:, 125:])  # outside the square: as given


def test_a_quiet_map_keeps_its_values_and_only_fills_its_holes():
    depth = np.full((80, 80), 0.9, np.float32)
    depth[30:50, 36:44] = 0.88  # a thin raised part the median would round off
    holed = depth.copy()
    holed[10, 10] = 0.0
    out = filtered(holed, (40, 40), half_px=35)
    assert out[10, 10] == pytest.approx(0.9)
    assert np.array_equal(out[holed > 0], holed[holed > 0])


def test_the_geometric_oracle_finds_a_dark_object_through_the_holes_of_a_realistic_frame():
    """The black frying pan on a wood table: the sensor drops most of its depth (dark) and its rim (edges);
    on the valid-median depth the object found is the one the perfect render shows (IoU 0.16 on raw depth)."""
    view, rgb, depth, _, _ = rendered("frying pan", 5001, room="textured")
    config = SegmentationConfig()
    masks = []
    for colour, z in ((view.rgb, view.depth_m), (rgb, depth)):
        scale = work_scale(colour.shape, config.work_side_px)
        found = find_object(resize_to(np.ascontiguousarray(colour), scale),
                            resize_to(np.asarray(z, np.float32), scale, nearest=True), config)
        assert found.source == "depth"
        masks.append(found.mask)
    ideal, real = masks
    assert (ideal & real).sum() / (ideal | real).sum() > 0.85

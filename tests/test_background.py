"""The object against a textured background, colour only: wood and cloth tables of the textured room,
and a real photograph (scikit-image's ``coffee``: a cup on a saucer on a wooden table)."""

from __future__ import annotations

import numpy as np
import pytest

from arm_agent.world import World, WorldConfig
from camera_agent.render import RenderConfig, SceneRenderer, load_model
from reasoner_agent.oracles.geometric.background import separate_from_background, textured_border
from reasoner_agent.oracles.geometric.segmentation import SegmentationConfig, resize_to, work_scale
from reasoner_agent.oracles.geometric.shape import analyse

BORDER = SegmentationConfig().border_frac


def _render(room: str, seed: int, name: str):
    world = World(WorldConfig(room=room), seed=seed, object_name=name)
    sim = world.to_sim_model("cell")
    with SceneRenderer(load_model(sim.mjcf, assets=sim.assets), RenderConfig(camera="overhead")) as renderer:
        renderer.set_state(world.qpos)
        view = renderer.render()
    table = np.median(view.depth_m[view.depth_m > 0])
    return view.rgb, (view.depth_m > 0) & (view.depth_m < table - 0.004)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


@pytest.mark.parametrize("seed", [1, 3])  # 1: a wood table, 3: cloth
def test_textured_table_is_told_apart_and_the_mug_handle_found_from_colour_alone(seed):
    rgb, truth = _render("textured", seed, "mug")
    assert textured_border(rgb, border_frac=BORDER)
    assert _iou(separate_from_background(rgb, border_frac=BORDER), truth) > 0.6
    shape = analyse(rgb, None, SegmentationConfig())
    assert shape.source == "texture" and shape.handle is not None


def test_plain_table_keeps_the_colour_model():
    rgb, _ = _render("plain", 1, "mug")
    assert not textured_border(rgb, border_frac=BORDER)
    assert analyse(rgb, None, SegmentationConfig()).source == "colour"


def test_real_photo_cup_and_saucer_cut_from_the_wooden_table():
    data = pytest.importorskip("skimage.data", reason="scikit-image ships the photograph")
    rgb = data.coffee()  # 400 x 600
    mask = separate_from_background(rgb, border_frac=BORDER)
    # Annotated by hand: the cup's handle, the saucer's rim, and bare table in the corners.
    for u, v in ((225, 268), (100, 250), (300, 360), (290, 60)):
        assert mask[v, u], (u, v)
    for u, v in ((560, 40), (40, 380), (560, 380), (520, 200)):
        assert not mask[v, u], (u, v)


def test_a_textured_scene_cuts_into_pieces_and_is_left_to_the_colour_model():
    data = pytest.importorskip("skimage.data", reason="scikit-image ships the photographs")
    for photo in (data.chelsea(), data.astronaut()):  # fur, a face: no object on a surface
        work = resize_to(photo, work_scale(photo.shape, SegmentationConfig().work_side_px))  # as the oracle sees it
        assert separate_from_background(work, border_frac=BORDER) is None

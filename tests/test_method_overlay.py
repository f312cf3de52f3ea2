"""The overlay: heat map of the picks, grasp point and axis, refined point."""

from __future__ import annotations

import cv2
import numpy as np

from reasoner_agent.method.pipeline import predict_grasp
from reasoner_agent.oracles.fakes.scripted import ScriptedOracle
from reasoner_agent.overlay import GRASP_RGB, REFINED_RGB, overlay_jpeg, render_overlay
from shared.messages import GraspOptions, Intrinsics

RGB = np.full((480, 640, 3), 100, np.uint8)
K = Intrinsics(fx=600.0, fy=600.0, cx=319.5, cy=239.5)


def grasp(depth=None, answers=None):
    oracle = ScriptedOracle(answers=answers) if answers is not None else ScriptedOracle.aiming_at([(320.0, 240.0)])
    return predict_grasp(RGB, oracle=oracle, depth=depth, intrinsics=K if depth is not None else None,
                         options=GraspOptions())


def test_heat_map_grasp_and_refined_point_are_drawn():
    depth = np.full((480, 640), 0.8, np.float32)
    depth[:, 345:350] = 0.7
    result = grasp(depth)
    image = render_overlay(RGB, result)
    assert image.shape == RGB.shape and image.dtype == np.uint8 and RGB.max() == 100  # input untouched
    u, v = (round(x) for x in result.pixel)
    ru, rv = (round(x) for x in result.refined_pixel)
    assert ru > u + 5  # the refinement moved right, onto the near strip
    assert tuple(image[v, u]) == GRASP_RGB and tuple(image[rv, ru]) == REFINED_RGB
    ring = round(result.clearance_px)
    assert np.abs(image[rv, ru + ring].astype(int) - REFINED_RGB).max() < 60  # the clearance circle
    far = image[470, 10]
    assert tuple(far) == (100, 100, 100)  # no cell there
    heat = image[rv + 3, ru - 14]
    assert heat[0] > heat[1] + 20  # red where the picks agree


def test_jpeg_decodes_to_the_overlay_size():
    data = overlay_jpeg(RGB, grasp())
    assert data[:2] == b"\xff\xd8"
    assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR).shape == RGB.shape


def test_a_failed_grasp_still_renders_with_its_reason():
    result = grasp(answers=[None] * 12)
    assert not result.ok
    image = render_overlay(RGB, result)
    assert (image[:20, :200, 0] > 200).any()  # the caption in light red
    assert not (np.all(image == GRASP_RGB, axis=-1)).any()

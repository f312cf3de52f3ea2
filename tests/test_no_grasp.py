"""Honest "no grasp": nothing to grasp is said so, a fallback guess is
marked as one, and a grasp without depth has no depth (null, not 0 m)."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from skimage import data as photos  # ships a photo of a cat and one of an astronaut

from reasoner_agent.method.pipeline import predict_grasp
from reasoner_agent.oracles.base import CellAnswer, says_no_object
from reasoner_agent.oracles.chat.openai import OpenAIConfig, OpenAIOracle
from reasoner_agent.oracles.fakes.scripted import ScriptedOracle
from reasoner_agent.oracles.fakes.server import FakeLmmServer
from reasoner_agent.oracles.geometric.oracle import GeometricOracle
from reasoner_agent.overlay import GUESS_RGB, render_overlay
from tests.helpers.processes import REPO


def predict_json(rgb_path) -> tuple[int, dict]:
    out = subprocess.run([sys.executable, "-m", "reasoner_agent.predict", "--rgb", str(rgb_path), "--json"], cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    return out.returncode, json.loads(out.stdout)


def empty_table() -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.clip(rng.normal((150, 140, 120), 2.0, (480, 640, 3)), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("name", ["cat", "person", "empty table"])
def test_the_geometric_oracle_says_no_object(name, tmp_path):
    rgb = {"cat": photos.chelsea, "person": photos.astronaut, "empty table": empty_table}[name]()
    path = tmp_path / "photo.png"
    cv2.imwrite(str(path), cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    code, result = predict_json(path)
    assert code == 1 and result["status"] == "no_object" and result["queries"] == 0
    assert says_no_object(result["error"]) and result["depth_m"] is None and result["p_camera"] is None


def test_an_object_on_a_table_is_still_an_object():
    rgb = np.full((480, 640, 3), (170, 165, 150), np.uint8)
    cv2.ellipse(rgb, (320, 240), (90, 22), 25, 0, 360, (200, 40, 30), -1)  # a handle-like bar
    result = predict_grasp(rgb, oracle=GeometricOracle())
    assert result.ok and not result.guess and result.depth_m is None and result.p_camera is None


@pytest.mark.parametrize("context,none", [
    ("There is no object in this image.", True), ("None.", True), ("I see no graspable object here.", True),
    ("No object to grasp: an empty table.", True), ("The image shows no items, only a wooden table.", True),
    ("A red mug with a loop handle.", False), ("A box with no lid, standing on a table.", False),
    ("A cat sitting on nothing in particular.", False),
])
def test_what_counts_as_no_object(context, none):
    assert says_no_object(context) is none


def test_an_lmm_that_says_there_is_nothing_gets_no_grid_questions():
    def reply(request) -> str:
        return "GRID_CELL: 4\nEXPLANATION: middle" if request.is_grp else "There is no object in this image, only a cat."

    with FakeLmmServer(responder=reply) as srv:
        oracle = OpenAIOracle(OpenAIConfig(base_url=srv.base_url, model="fake-vision"))
        try:
            result = predict_grasp(empty_table(), oracle=oracle)
        finally:
            oracle.close()
        grp = [r for r in srv.requests if r.is_grp]
    assert result.status == "no_object" and "only a cat" in result.error and result.queries == 0 and not grp


def test_a_fallback_guess_is_marked_in_json_and_overlay():
    rgb = np.full((480, 640, 3), 120, np.uint8)
    oracle = ScriptedOracle(answers=lambda view, _p: CellAnswer(cell=0, explanation="nothing in view", guess=True))
    result = predict_grasp(rgb, oracle=oracle)
    assert result.ok and "no grasp region" in result.guess and json.loads(json.dumps(result.to_dict()))["guess"]
    band = render_overlay(rgb, result)[-3]
    assert (np.abs(band.astype(int) - GUESS_RGB).sum(axis=1) < 30).mean() > 0.5
    seen = predict_grasp(rgb, oracle=ScriptedOracle(answers=[0] * 12))
    assert seen.guess == "" and not (np.abs(render_overlay(rgb, seen)[-3].astype(int) - GUESS_RGB).sum(axis=1)
                                     < 30).any()


def test_the_arm_refuses_a_grasp_without_depth_and_reads_old_zeros_as_none():
    from arm_agent.deproject import DeprojectionError, deproject
    from shared.messages import FrameRef, Grasp, Header, Intrinsics, Pose

    frame = FrameRef(camera="overhead", header=Header(), intrinsics=Intrinsics(fx=600.0, fy=600.0, cx=320.0, cy=240.0),
                     T_world_camera=Pose(p=(0.5, 0.0, 1.2)), width=640, height=480)
    with pytest.raises(DeprojectionError, match="no depth"):
        deproject(Grasp(header=Header(), frame=frame, pixel=(320.0, 240.0), refined_pixel=(320.0, 240.0)))
    old = Grasp(header=Header(), frame=frame, pixel=(320.0, 240.0), refined_pixel=(320.0, 240.0), depth_m=0.8,
                p_camera=(0.0, 0.0, 0.0), p_world=(0.0, 0.0, 0.0))  # a grasp recorded before null
    assert deproject(old).p_world[2] == pytest.approx(0.4, abs=1e-6)  # from the pixel at 0.8 m below the camera

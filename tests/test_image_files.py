"""shared.image_files: the one reader of RGB, depth and intrinsics files
(used by the camera's files source and by ``predict``), on real files."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from shared.image_files import (
    ImageFileError, check_same_size, load_camera, load_depth, load_intrinsics, load_rgb,
)
from shared.messages import Intrinsics, Pose


def test_rgb_comes_back_in_rgb_order_and_grey_becomes_three_channels(tmp_path):
    rgb = np.zeros((6, 8, 3), np.uint8)
    rgb[..., 0] = 200  # red
    cv2.imwrite(str(tmp_path / "c.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "g.png"), np.full((6, 8), 77, np.uint8))
    np.testing.assert_array_equal(load_rgb(tmp_path / "c.png"), rgb)
    grey = load_rgb(tmp_path / "g.png")
    assert grey.shape == (6, 8, 3) and (grey == 77).all()


def test_depth_png_in_mm_and_npy_in_m_agree_and_holes_become_zero(tmp_path):
    mm = np.array([[0, 700, 1234]], np.uint16)
    cv2.imwrite(str(tmp_path / "d.png"), mm)
    metres = np.array([[np.nan, 0.7, 1.234]], np.float32)
    np.save(tmp_path / "d.npy", metres[..., None])  # (h, w, 1) is taken as (h, w)
    with open(tmp_path / "bad.NPY", "wb") as f:  # np.save would append ".npy"
        np.save(f, np.array([[-1.0, np.inf, 0.5]], np.float64))
    np.testing.assert_allclose(load_depth(tmp_path / "d.png"), [[0.0, 0.7, 1.234]], atol=1e-6)
    np.testing.assert_allclose(load_depth(tmp_path / "d.npy"), [[0.0, 0.7, 1.234]], atol=1e-6)
    bad = load_depth(tmp_path / "bad.NPY")
    assert bad.dtype == np.float32 and bad.tolist() == [[0.0, 0.0, 0.5]]


def test_intrinsics_from_fields_or_k_and_the_optional_pose(tmp_path):
    (tmp_path / "k.json").write_text(json.dumps({"fx": 600, "fy": 610, "cx": 319.5, "cy": 239.5}))
    (tmp_path / "m.json").write_text(json.dumps({"K": [[600, 0, 319.5], [0, 610, 239.5], [0, 0, 1]],
                                                 "T_world_camera": {"p": [0.5, 0, 1.2], "q_wxyz": [0, 1, 0, 0]}}))
    expected = Intrinsics(fx=600.0, fy=610.0, cx=319.5, cy=239.5)
    assert load_camera(tmp_path / "k.json") == (expected, None)
    assert load_intrinsics(tmp_path / "m.json") == expected
    assert load_camera(tmp_path / "m.json")[1] == Pose(p=(0.5, 0.0, 1.2), q_wxyz=(0.0, 1.0, 0.0, 0.0))


@pytest.mark.parametrize("content, words", [
    ("{fx: 1", "unreadable JSON"),
    ("[1, 2]", "expected a JSON object"),
    ('{"fx": 600, "fy": 600, "cx": 320}', "missing cy"),
    ('{"fx": "wide", "fy": 600, "cx": 320, "cy": 240}', "must be numbers"),
    ('{"fx": -600, "fy": 600, "cx": 320, "cy": 240}', "got fx=-600"),
    ('{"fx": 600, "fy": 600, "cx": NaN, "cy": 240}', "finite principal point"),
    ('{"fx": Infinity, "fy": 600, "cx": 320, "cy": 240}', "got fx=inf"),
    ('{"K": [[1, 0], [0, 1]]}', "K must be 3x3"),
    ('{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "T_world_camera": {"p": [0, 0]}}', "T_world_camera"),
])
def test_bad_intrinsics_name_the_file_and_say_what_is_expected(tmp_path, content, words):
    path = tmp_path / "cam.json"
    path.write_text(content)
    with pytest.raises(ImageFileError) as info:
        load_camera(path)
    message = str(info.value)
    assert message.startswith(f"intrinsics file {path}: ") and words in message and "\n" not in message


def test_missing_unreadable_and_wrong_kind_of_files(tmp_path):
    (tmp_path / "junk.png").write_bytes(b"\x00garbage\xff")
    (tmp_path / "junk.npy").write_bytes(b"\x00garbage\xff")
    cv2.imwrite(str(tmp_path / "eight.png"), np.ones((4, 4), np.uint8))
    np.save(tmp_path / "ints.npy", np.ones((4, 4), np.int32))
    cases = [
        (load_rgb, "nowhere.png", "RGB image {}: does not exist"),
        (load_rgb, ".", "RGB image {}: does not exist (it is a folder)"),
        (load_rgb, "junk.png", "RGB image {}: unreadable"),
        (load_depth, "junk.png", "depth map {}: unreadable"),
        (load_depth, "junk.npy", "depth map {}: unreadable .npy"),
        (load_depth, "eight.png", "depth map {}: expected a single-channel 16-bit PNG in millimetres, got uint8"),
        (load_depth, "ints.npy", "depth map {}: expected an (h, w) float array in metres"),
        (load_camera, "nowhere.json", "intrinsics file {}: does not exist"),
    ]
    for load, name, expected in cases:
        path = tmp_path / name
        with pytest.raises(ImageFileError) as info:
            load(path)
        assert str(info.value).startswith(expected.format(path)), (name, str(info.value))


def test_size_check_names_both_files():
    with pytest.raises(ImageFileError, match=r"d\.png: depth is 3x2 but c\.png is 4x2; they must be the same size"):
        check_same_size(np.zeros((2, 4, 3), np.uint8), np.zeros((2, 3), np.float32), rgb_path="c.png",
                        depth_path="d.png")
    check_same_size(np.zeros((2, 4, 3), np.uint8), np.zeros((2, 4), np.float32), rgb_path="c", depth_path="d")

"""``oracle-grasp predict`` as a user runs it: a subprocess on real files."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
FIELDS = {"pixel", "angle_deg", "depth_m", "p_camera", "picks", "scene_context", "stopped_early", "queries",
          "timings_s", "oracle", "refined_pixel", "status"}


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "reasoner_agent.predict", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=60)


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("predict")
    rgb = np.full((480, 640, 3), 90, np.uint8)
    cv2.rectangle(rgb, (250, 200), (400, 260), (200, 60, 40), -1)
    depth_mm = np.full((480, 640), 800, np.uint16)
    depth_mm[200:261, 250:401] = 700
    depth_mm[240, 330] = 0  # a hole
    paths = {name: d / name for name in ("rgb.png", "depth.png", "depth.npy", "small.npy", "k.json", "bad_k.json",
                                         "script.json", "empty.json")}
    cv2.imwrite(str(paths["rgb.png"]), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(paths["depth.png"]), depth_mm)
    np.save(paths["depth.npy"], depth_mm.astype(np.float32) / 1000.0)
    np.save(paths["small.npy"], np.ones((240, 320), np.float32))
    paths["k.json"].write_text(json.dumps({"fx": 600.0, "fy": 600.0, "cx": 319.5, "cy": 239.5}))
    paths["bad_k.json"].write_text(json.dumps({"fx": -1.0, "fy": 600.0, "cx": 319.5, "cy": 239.5}))
    cells = [4, 9, 12, 20, 27, 33, 4, 5, 7]
    paths["script.json"].write_text(json.dumps({"scene_context": "a red box", "picks": [{"cell": c} for c in cells]}))
    paths["empty.json"].write_text(json.dumps({"picks": [None] * 12}))
    return paths


def scripted(files, *extra: str) -> list[str]:
    return ["--rgb", str(files["rgb.png"]), "--oracle", "scripted", "--script", str(files["script.json"]), *extra]


def test_json_output_with_png_and_npy_depth(files, tmp_path):
    overlay = tmp_path / "grasp.png"
    out = run(*scripted(files, "--depth", str(files["depth.png"]), "--intrinsics", str(files["k.json"]),
                        "--overlay", str(overlay), "--json"))
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert FIELDS <= set(result) and result["status"] == "ok"
    assert 0 <= result["pixel"][0] < 640 and 0 <= result["pixel"][1] < 480
    assert -90.0 <= result["angle_deg"] < 90.0 and result["scene_context"] == "a red box"
    assert result["queries"] == len(result["picks"]) and result["oracle"] == "scripted"
    assert result["depth_m"] > 0 and result["p_camera"][2] == pytest.approx(result["depth_m"])
    assert cv2.imread(str(overlay)).shape == (480, 640, 3)
    npy = json.loads(run(*scripted(files, "--depth", str(files["depth.npy"]), "--intrinsics", str(files["k.json"]),
                                   "--json")).stdout)
    assert npy["refined_pixel"] == result["refined_pixel"] and npy["depth_m"] == pytest.approx(result["depth_m"])


def test_a_json_output_replays_to_the_same_grasp(files, tmp_path):
    first = run(*scripted(files, "--json", "--schedule", "sequential"))
    saved = tmp_path / "run.json"
    saved.write_text(first.stdout)
    again = run("--rgb", str(files["rgb.png"]), "--oracle", "scripted", "--script", str(saved), "--json")
    a, b = json.loads(first.stdout), json.loads(again.stdout)
    assert (a["pixel"], a["angle_deg"], a["scene_context"]) == (b["pixel"], b["angle_deg"], b["scene_context"])
    assert [p["cell"] for p in a["picks"]] == [p["cell"] for p in b["picks"]]


def test_summary_for_a_person(files):
    out = run(*scripted(files))
    want = json.loads(run(*scripted(files, "--json")).stdout)
    assert out.returncode == 0, out.stderr
    first, *rest = out.stdout.splitlines()
    u, v, angle = (float(x) for x in re.match(r"grasp pixel \((\S+), (\S+)\), axis (\S+) deg", first).groups())
    assert (u, v) == pytest.approx(want["pixel"], abs=0.05) and angle == pytest.approx(want["angle_deg"], abs=0.05)
    stopped = "yes" if want["stopped_early"] else "no"
    assert any(line.startswith(f"{want['queries']} queries ({sum(p['skipped'] for p in want['picks'])} skipped), "
                               f"stopped early: {stopped}, oracle scripted") for line in rest), rest
    assert "scene: a red box" in rest


def test_no_grasp_exits_1_and_still_prints_json(files):
    out = run("--rgb", str(files["rgb.png"]), "--oracle", "scripted", "--script", str(files["empty.json"]), "--json")
    assert out.returncode == 1 and json.loads(out.stdout)["status"] == "failed"
    assert out.stderr.strip().count("\n") == 0 and "no grasp" in out.stderr


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("case", ["missing", "size", "intrinsics", "no_intrinsics", "unreachable", "grids",
                                  "not_an_image", "depth_8bit", "intrinsics_key", "flag_for_another_oracle",
                                  "overlay_no_suffix", "overlay_bad_suffix", "overlay_no_folder",
                                  "scripted_without_script", "annotation_on_a_photo"])
def test_errors_are_one_clear_line(files, case):
    rgb = ["--rgb", str(files["rgb.png"])]
    args, expect = {
        "missing": (["--rgb", str(files["rgb.png"]) + ".nope"], "does not exist"),
        "size": (scripted(files, "--depth", str(files["small.npy"]), "--intrinsics", str(files["k.json"])),
                 "same size"),
        "intrinsics": (scripted(files, "--depth", str(files["depth.png"]), "--intrinsics", str(files["bad_k.json"])),
                       "positive focal"),
        "no_intrinsics": (scripted(files, "--depth", str(files["depth.png"])), "--intrinsics"),
        "unreachable": (rgb + ["--oracle", "openai", "--base-url", f"http://127.0.0.1:{closed_port()}/v1",
                               "--model", "m", "--oracle-option", "max_retries=0"], "could not answer"),
        "grids": (scripted(files, "--grids", "3by4"), "--grids"),
        "not_an_image": (["--rgb", str(files["k.json"])], "k.json: unreadable"),
        "depth_8bit": (scripted(files, "--depth", str(files["rgb.png"]), "--intrinsics", str(files["k.json"])),
                       "16-bit PNG"),
        "intrinsics_key": (scripted(files, "--depth", str(files["depth.png"]), "--intrinsics",
                                    str(files["script.json"])), "missing fx, fy, cx, cy"),
        "flag_for_another_oracle": (rgb + ["--api-key", "sk-x"], "--api-key is for --oracle openai or ollama"),
        "overlay_no_suffix": (scripted(files, "--overlay", str(files["rgb.png"].parent / "out")), "ending in .png"),
        "overlay_bad_suffix": (scripted(files, "--overlay", "out.xyz"), "ending in .png"),
        "overlay_no_folder": (scripted(files, "--overlay", "no/such/dir/o.png"), "does not exist"),
        "scripted_without_script": (rgb + ["--oracle", "scripted"], "needs --script"),
        "annotation_on_a_photo": (rgb + ["--oracle", "annotation"], "image files lack"),
    }[case]
    out = run(*args)
    assert out.returncode == (3 if case == "unreachable" else 2), out.stdout
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert expect in lines[0] and lines[0].startswith("oracle-grasp predict: ")


def test_openai_oracle_end_to_end_with_an_api_key_and_both_schedules(files):
    from reasoner_agent.oracles.fakes.server import FakeLmmServer

    common = ["--rgb", str(files["rgb.png"]), "--depth", str(files["depth.png"]), "--intrinsics",
              str(files["k.json"]), "--json", "--oracle", "openai", "--model", "fake-vision", "--api-key", "sk-flag"]
    with FakeLmmServer() as server:
        runs = {schedule: run(*common, "--base-url", server.base_url, "--schedule", schedule)
                for schedule in ("sequential", "concurrent")}
        headers = [r.headers.get("authorization") for r in server.requests]
    for out in runs.values():
        assert out.returncode == 0, out.stderr
    seq, con = (json.loads(runs[s].stdout) for s in ("sequential", "concurrent"))
    assert FIELDS <= set(seq) and (seq["oracle"], seq["model"]) == ("openai", "fake-vision")
    assert seq["scene_context"] and seq["queries"] == len(seq["picks"]) > 0
    assert {"scp", "grp", "total", "oracle_wait", "method"} <= set(seq["timings_s"])
    assert (seq["pixel"], seq["angle_deg"], seq["depth_m"]) == (con["pixel"], con["angle_deg"], con["depth_m"])
    assert [p["cell"] for p in seq["picks"]] == [p["cell"] for p in con["picks"]]
    assert headers and set(headers) == {"Bearer sk-flag"}

"""The geometric oracle on images it has never seen: shapes drawn here (a mug,
a hammer, a pan, a box, a bottle seen from above) on several backgrounds,
with and without depth, with noise, plus a MuJoCo render with shadows.
The pick must fall on the handle when there is one, on the object otherwise,
and the method fed by it must find the handle's axis.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import threading
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np
import pytest

from reasoner_agent.method.pipeline import predict_grasp
from reasoner_agent.oracles import make_oracle
from reasoner_agent.oracles.base import GridView, Oracle, PixelAnnotation, SceneHint, says_no_object
from reasoner_agent.oracles.geometric import oracle as geometric
from reasoner_agent.oracles.geometric.along_part import MIN_SHARE
from reasoner_agent.oracles.geometric.oracle import GeometricOracle
from reasoner_agent.oracles.geometric.segmentation import SegmentationConfig
from shared.errors import ConfigError

W, H = 640, 480
GRIDS = [(3, 3), (5, 4), (7, 6), (9, 9)]
IDENTITY = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass
class Picture:
    rgb: np.ndarray
    depth: np.ndarray | None
    object_mask: np.ndarray
    handle_mask: np.ndarray  # all False for objects without a handle


def _background(kind: str, rng: np.random.Generator) -> np.ndarray:
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    if kind == "uniform":
        return np.broadcast_to(np.float32([200, 195, 185]), (H, W, 3)).copy()
    if kind == "gradient":
        t = (xx / W * 0.6 + yy / H * 0.4)[..., None]
        return (1 - t) * np.float32([90, 120, 160]) + t * np.float32([170, 190, 210])
    if kind == "two-tone":  # a wall behind the table
        img = np.broadcast_to(np.float32([120, 85, 60]), (H, W, 3)).copy()
        img[: H // 5] = (230, 230, 225)
        return img
    noise = cv2.GaussianBlur(rng.normal(0, 25, (H, W)).astype(np.float32), (0, 0), 3)  # "textured"
    return np.float32([150, 140, 120]) + noise[..., None] * np.float32([1.0, 0.9, 0.7])


def _fill(mask: np.ndarray, centre, size, angle_deg: float = 0.0) -> None:
    corners = cv2.boxPoints((tuple(map(float, centre)), tuple(map(float, size)), angle_deg))
    cv2.fillPoly(mask, [np.round(corners).astype(np.int32)], 1)


def _shapes(kind: str, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    body, handle = np.zeros((H, W), np.uint8), np.zeros((H, W), np.uint8)
    x, y = int(c[0]), int(c[1])
    if kind == "mug":  # side view: a body and a C-shaped handle
        _fill(body, c, (120, 150))
        cv2.ellipse(handle, (x + 60, y), (45, 50), 0, -90, 90, 1, 14)
    elif kind == "mug-top":  # from above: a disc and a small loop
        cv2.circle(body, (x, y), 70, 1, -1)
        cv2.ellipse(handle, (x + 70, y), (35, 28), 0, -90, 90, 1, 10)
    elif kind == "hammer":  # a thin shaft and a heavy head at its end
        _fill(handle, (x - 40, y), (260, 24))
        _fill(body, (x + 110, y), (50, 150))
    elif kind == "pan":
        cv2.circle(body, (x + 60, y), 95, 1, -1)
        _fill(handle, (x - 120, y), (170, 26))
    elif kind == "kettle-top":  # from above: a body, a spout reaching out, an arched handle over the lid
        cv2.circle(body, (x, y), 80, 1, -1)
        _fill(handle, (x, y), (130, 16))
        _fill(body, (x - 105, y + 30), (70, 18), 30.0)
    elif kind == "box":
        _fill(body, c, (220, 140))
    elif kind == "bottle-top":
        cv2.circle(body, (x, y), 60, 1, -1)
    return body, handle if kind == "kettle-top" else handle & (1 - body)


def draw(kind: str, *, bg: str = "uniform", colour=(200, 40, 40), noise: float = 0.0, depth: bool = False,
         angle: float = 25.0, centre=(320, 240), seed: int = 0) -> Picture:
    """A synthetic scene: ``kind`` turned by ``angle`` degrees about ``centre`` on ``bg``."""
    rng = np.random.default_rng(seed)
    body, handle = _shapes(kind, np.asarray(centre, float))
    turn = cv2.getRotationMatrix2D(tuple(map(float, centre)), angle, 1.0)
    body, handle = (cv2.warpAffine(m, turn, (W, H), flags=cv2.INTER_NEAREST) for m in (body, handle))
    img = _background(bg, rng)
    img[body > 0] = colour
    img[handle > 0] = np.float32(colour) * 0.8  # handles often differ a little in tone
    rgb = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    d = None
    if depth:  # a tilted table ~0.9 m away, the body 9 cm and the handle 6 cm above it, 2 % holes
        yy, xx = np.mgrid[0:H, 0:W]
        d = 1.0 / (1.0 / 0.9 + 0.15 * (yy / H - 0.5) + 0.05 * (xx / W - 0.5))
        heights = (0.12, 0.17) if kind == "kettle-top" else (0.09, 0.06)  # a kettle's handle stands over it
        d = d - np.where(handle > 0, heights[1], np.where(body > 0, heights[0], 0.0))
        d = d + rng.normal(0, 0.002 if noise else 0.0, (H, W))
        d[rng.random((H, W)) < 0.02] = 0.0
        d = d.astype(np.float32)
    return Picture(rgb=rgb, depth=d, object_mask=(body | handle) > 0, handle_mask=handle > 0)


def grid_view(rgb, depth, cols, rows, *, affine=IDENTITY, size=(W, H), round="initial", hint=None,
              index=0) -> GridView:
    """A GridView as the method builds one: the view warped from the original,
    its cells cut in view pixels and mapped back to original pixels."""
    affine = np.asarray(affine, float)
    same = np.array_equal(affine, IDENTITY) and size == (rgb.shape[1], rgb.shape[0])
    raw = rgb if same else cv2.warpAffine(rgb, affine, size, flags=cv2.INTER_LINEAR, borderValue=0)
    d = depth if same or depth is None else cv2.warpAffine(depth, affine, size, flags=cv2.INTER_NEAREST)
    xs, ys = -0.5 + np.arange(cols + 1) * size[0] / cols, -0.5 + np.arange(rows + 1) * size[1] / rows
    cells = np.array([[(xs[c], ys[r]), (xs[c + 1], ys[r]), (xs[c + 1], ys[r + 1]), (xs[c], ys[r + 1])]
                      for r in range(rows) for c in range(cols)])
    back = cv2.invertAffineTransform(affine)
    return GridView(image=raw, raw=raw, depth=d, cols=cols, rows=rows, cells_px=cells @ back[:, :2].T + back[:, 2],
                    view_from_original=affine, round=round, hint=hint, index=index)


def turned_crop(cu, cv, side, *, angle=0.0, target=480):
    """view_from_original of a square crop of ``side`` px at (cu, cv), turned by −angle."""
    c, s = np.cos(angle), np.sin(angle)
    linear = target / side * np.array([[c, s], [-s, c]])
    offset = np.array([(target - 1) / 2] * 2) - linear @ np.array([cu, cv])
    return np.hstack([linear, offset[:, None]]), (target, target)


def overlaps(view: GridView, mask: np.ndarray) -> np.ndarray:
    """Pixels of ``mask`` (original image) inside every cell."""
    out = []
    for polygon in view.cells_px:
        cell = np.zeros(mask.shape, np.uint8)
        cv2.fillConvexPoly(cell, np.round(polygon * 16).astype(np.int32), 1, cv2.LINE_8, 4)
        out.append(int((cell.astype(bool) & mask).sum()))
    return np.array(out)


def assert_on(view: GridView, cell: int, mask: np.ndarray, *, part: str, least: float = MIN_SHARE) -> None:
    # The chosen cell must show a fair share of the part: at least ``least`` of what the best
    # cell holds (the oracle takes, along the part, any cell with MIN_SHARE of the best's heat).
    counts = overlaps(view, mask)
    assert counts[cell] >= least * counts.max(), f"cell {cell} holds {counts[cell]} px of the {part}; best {counts.max()}"


HANDLED = [("mug", "uniform", (200, 40, 40)), ("mug-top", "gradient", (40, 90, 200)),
           ("hammer", "two-tone", (60, 160, 60)), ("pan", "textured", (40, 40, 40))]


@pytest.mark.parametrize("with_depth", [False, True], ids=["rgb", "rgbd"])
@pytest.mark.parametrize("kind,bg,colour", HANDLED, ids=[h[0] for h in HANDLED])
def test_pick_falls_on_the_handle(kind, bg, colour, with_depth):
    scene = draw(kind, bg=bg, colour=colour, noise=8, depth=with_depth, angle=25)
    oracle, best = GeometricOracle(), GeometricOracle(picks="best-share")
    assert "handle" in oracle.describe(scene.rgb, prompt="")
    for index, (cols, rows) in enumerate(GRIDS):
        view = grid_view(scene.rgb, scene.depth, cols, rows, index=index)
        answer = oracle.select_cell(view, prompt="")
        assert 0 <= answer.cell < view.n_cells and "handle" in answer.explanation
        assert_on(view, answer.cell, scene.handle_mask, part="handle")
        # The former choice, still on offer: the cell with the most of the handle every time.
        assert_on(view, best.select_cell(view, prompt="").cell, scene.handle_mask, part="handle", least=0.5)


@pytest.mark.parametrize("bg", ["uniform", "textured"])
def test_depth_finds_a_handle_over_the_top_before_a_spout(bg):
    # Seen from above, a kettle's arched handle lies inside its outline: only depth
    # tells it stands over the lid. The spout reaches out, but is not the handle.
    scene = draw("kettle-top", bg=bg, noise=6, depth=True, colour=(170, 170, 175), angle=35)
    oracle = GeometricOracle()
    for cols, rows in GRIDS:
        view = grid_view(scene.rgb, scene.depth, cols, rows)
        answer = oracle.select_cell(view, prompt="")
        assert "over the top" in answer.explanation
        assert_on(view, answer.cell, scene.handle_mask, part="handle over the top")


def test_raised_end_of_a_pan_handle_is_not_over_the_top():
    scene = draw("pan", bg="uniform", noise=4, depth=True)
    rising = np.where(scene.handle_mask, np.linspace(0.0, 0.06, W)[None, ::-1], 0.0).astype(np.float32)
    depth = scene.depth - rising  # the handle climbs to 12 cm, above the 9 cm pan, at its far end
    view = grid_view(scene.rgb, depth, 5, 4)
    answer = GeometricOracle().select_cell(view, prompt="")
    assert "reaching out" in GeometricOracle().describe(scene.rgb, prompt="") and "over the top" not in answer.explanation
    assert_on(view, answer.cell, scene.handle_mask, part="handle")


@pytest.mark.slow
@pytest.mark.parametrize("with_depth", [False, True], ids=["rgb", "rgbd"])
@pytest.mark.parametrize("bg", ["uniform", "gradient", "two-tone", "textured"])
@pytest.mark.parametrize("kind", ["mug", "mug-top", "hammer", "pan"])
@pytest.mark.parametrize("angle,centre", [(-60, (300, 250)), (140, (360, 220))], ids=["turned", "moved"])
def test_pick_falls_on_the_handle_everywhere(kind, bg, with_depth, angle, centre):
    scene = draw(kind, bg=bg, noise=12, depth=with_depth, angle=angle, centre=centre, colour=(90, 60, 160))
    oracle = GeometricOracle()
    for cols, rows in GRIDS:
        view = grid_view(scene.rgb, scene.depth, cols, rows)
        assert_on(view, oracle.select_cell(view, prompt="").cell, scene.handle_mask, part="handle")


@pytest.mark.parametrize("kind,bg,with_depth", [("box", "textured", False), ("box", "gradient", True),
                                                 ("bottle-top", "two-tone", False), ("bottle-top", "uniform", True)])
def test_pick_without_handle_falls_on_the_middle_of_the_object(kind, bg, with_depth):
    scene = draw(kind, bg=bg, noise=8, depth=with_depth, angle=20, centre=(290, 260))
    oracle = GeometricOracle()
    assert "no distinct handle" in oracle.describe(scene.rgb, prompt="")
    ys, xs = np.nonzero(scene.object_mask)
    for cols, rows in GRIDS:
        view = grid_view(scene.rgb, scene.depth, cols, rows)
        cell = oracle.select_cell(view, prompt="").cell
        assert_on(view, cell, scene.object_mask, part="object")
        centre = view.cells_px[cell].mean(axis=0)
        cell_diagonal = np.hypot(W / cols, H / rows)
        assert np.hypot(*(centre - (xs.mean(), ys.mean()))) <= cell_diagonal


def test_crops_and_turned_views_read_the_whole_frame():
    # A crop the object fills leaves no background to learn from: the oracle must
    # carry the analysis of the whole frame into it, and into a turned view.
    scene = draw("hammer", bg="textured", noise=8, angle=-30)
    oracle = GeometricOracle()
    oracle.describe(scene.rgb, prompt="")
    ys, xs = np.nonzero(scene.object_mask)
    for side, angle in [(150, 0.0), (220, 0.5), (700, -0.52)]:
        affine, size = turned_crop(xs.mean(), ys.mean(), side, angle=angle)
        view = grid_view(scene.rgb, None, 5, 5, affine=affine, size=size, round="crop")
        assert_on(view, oracle.select_cell(view, prompt="").cell, scene.handle_mask, part="handle")


MUG_GEOMS = """
  <geom type="cylinder" size="0.04 0.05" pos="0 0 0.05" rgba="0.85 0.85 0.8 1"/>
  <geom name="h1" type="box" size="0.025 0.006 0.006" pos="0.062 0 0.08" rgba="0.85 0.85 0.8 1"/>
  <geom name="h2" type="box" size="0.006 0.006 0.028" pos="0.083 0 0.05" rgba="0.85 0.85 0.8 1"/>
  <geom name="h3" type="box" size="0.025 0.006 0.006" pos="0.062 0 0.02" rgba="0.85 0.85 0.8 1"/>"""
HAMMER_GEOMS = """
  <geom name="h1" type="capsule" size="0.012 0.1" pos="-0.03 0 0.012" euler="0 90 0" rgba="0.6 0.4 0.2 1"/>
  <geom type="box" size="0.018 0.055 0.02" pos="0.09 0 0.02" rgba="0.3 0.3 0.35 1"/>"""


@pytest.mark.parametrize("geoms,handle_geoms", [(MUG_GEOMS, ("h1", "h2", "h3")), (HAMMER_GEOMS, ("h1",))],
                         ids=["mug", "hammer"])
def test_mujoco_render_with_shadows(geoms, handle_geoms):
    rgb, depth, handle = render(geoms, handle_geoms)
    for d in (None, depth):
        oracle = GeometricOracle()
        assert "handle-like part reaching out" in oracle.describe(rgb, prompt="")
        for cols, rows in GRIDS:
            view = grid_view(rgb, d, cols, rows)
            answer = oracle.select_cell(view, prompt="")
            assert "over the top" not in answer.explanation  # a hammer's head is no bar over a body
            assert_on(view, answer.cell, handle, part="handle")


def render(geoms: str, handle_geoms: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(RGB, depth, handle mask) of an object on a checkered table, oblique camera, a light casting shadows."""
    xml = f"""<mujoco><visual><global offwidth="{W}" offheight="{H}"/></visual>
      <asset><texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.45 0.35" rgb2="0.5 0.42 0.33"
        width="64" height="64"/><material name="table" texture="grid" texrepeat="8 8"/></asset>
      <worldbody><light pos="0.3 0.2 1.5" dir="-0.2 -0.1 -1" castshadow="true"/>
        <geom type="plane" size="0.6 0.6 0.01" material="table"/>
        <camera name="top" pos="0.05 -0.25 0.6" xyaxes="1 0 0 0 0.92 0.39" fovy="55"/>
        <body name="object" euler="0 0 35">{geoms}</body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, H, W) as renderer:
        renderer.update_scene(data, "top")
        rgb = renderer.render().copy()
        renderer.enable_depth_rendering()
        renderer.update_scene(data, "top")
        depth = renderer.render().copy()
        renderer.disable_depth_rendering()
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, "top")
        seg = renderer.render()[..., 0].copy()
    return rgb, depth, np.isin(seg, [model.geom(n).id for n in handle_geoms])


def handle_axis(mask: np.ndarray) -> float:
    ys, xs = np.nonzero(mask)
    eigval, eigvec = np.linalg.eigh(np.cov(np.stack([xs, ys]).astype(float)))
    return float(np.arctan2(eigvec[1, 1], eigvec[0, 1]))


def axis_errors_deg(kind: str, *, with_depth: bool, picks: str = "along-part") -> np.ndarray:
    """|θ − the handle's axis| of the whole method, for ``kind`` turned every 20°."""
    errors = []
    for angle in range(-80, 100, 20):
        scene = draw(kind, bg="gradient", noise=6, depth=with_depth, angle=angle, colour=(150, 60, 40))
        grasp = predict_grasp(scene.rgb, depth=scene.depth, oracle=GeometricOracle(picks=picks))
        u, v = (int(round(c)) for c in grasp.pixel)
        # Within a fine cell's half side: the coarse grids' centres pull the centroid off a thin handle.
        near = scene.handle_mask[max(v - 20, 0) : v + 21, max(u - 20, 0) : u + 21]
        assert near.any(), f"grasp off the handle at {angle}°"
        gap = grasp.angle_rad - handle_axis(scene.handle_mask)
        errors.append(abs((gap + np.pi / 2) % np.pi - np.pi / 2))
    return np.degrees(errors)


@pytest.mark.parametrize("with_depth", [False, True], ids=["rgb", "rgbd"])
@pytest.mark.parametrize("kind", ["pan", "hammer"])
def test_the_method_finds_the_handle_axis(kind, with_depth):
    # The paper's point: picks spread along an elongated part give its axis to the PCA.
    errors = axis_errors_deg(kind, with_depth=with_depth)
    assert errors.mean() < 12.0 and np.median(errors) < 10.0, np.round(errors, 1)


def test_best_share_picks_leave_the_axis_to_the_grid():
    # Every pick on the handle's best cell: the centres' spread is the grid's, not the handle's.
    best_share = axis_errors_deg("pan", with_depth=False, picks="best-share").mean()
    assert best_share > 20.0 and best_share > 2.0 * axis_errors_deg("pan", with_depth=False).mean()


def test_describe_speaks_of_colour_shape_and_handle_side():
    mug = draw("mug", colour=(200, 40, 40), angle=0)
    sentence = GeometricOracle().describe(mug.rgb, prompt="")
    assert sentence.startswith("A red") and "handle" in sentence and "on its right" in sentence
    hammer = draw("hammer", colour=(40, 90, 200), angle=0)
    assert "on its left" in GeometricOracle().describe(hammer.rgb, prompt="")  # the shaft, not the head


def test_empty_scene_says_there_is_no_object():
    plain = draw("box", bg="uniform", colour=(200, 195, 185), noise=3)  # the box has the table's colour
    oracle = GeometricOracle()
    assert says_no_object(oracle.describe(plain.rgb, prompt=""))
    answer = oracle.select_cell(grid_view(plain.rgb, None, 3, 3), prompt="")
    assert answer.cell is None and says_no_object(answer.error)  # no confident middle cell


def test_answers_are_deterministic_and_the_hint_is_ignored():
    scene = draw("pan", bg="gradient", noise=10, depth=True)
    first = [GeometricOracle().select_cell(grid_view(scene.rgb, scene.depth, c, r), prompt="") for c, r in GRIDS]
    hint = SceneHint(annotations=[PixelAnnotation(u=5.0, v=5.0, angle_rad=0.0)], object_name="decoy")
    oracle = GeometricOracle()
    again = [oracle.select_cell(grid_view(scene.rgb, scene.depth, c, r, hint=hint), prompt="") for c, r in GRIDS]
    assert [(a.cell, a.explanation) for a in first] == [(a.cell, a.explanation) for a in again]


def test_concurrent_picks_analyse_once_and_agree(monkeypatch):
    calls = []
    real = geometric.analyse
    monkeypatch.setattr(geometric, "analyse", lambda *a, **k: calls.append(1) or real(*a, **k))
    scene = draw("mug-top", bg="textured", noise=8, depth=True)
    views = [grid_view(scene.rgb, scene.depth, c, r) for c in range(3, 10) for r in (3, 6)]
    sequential = [GeometricOracle().select_cell(v, prompt="").cell for v in views]
    calls.clear()
    oracle, answers, start = GeometricOracle(), [None] * len(views), threading.Barrier(len(views))

    def ask(i: int) -> None:
        start.wait(timeout=10)
        answers[i] = oracle.select_cell(views[i], prompt="").cell

    threads = [threading.Thread(target=ask, args=(i,)) for i in range(len(views))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert answers == sequential
    assert len(calls) == 1  # one frame, one analysis, however many grids ask at once


def test_options_are_checked_and_listed():
    oracle = make_oracle("geometric", work_side_px=256, cache_size=4)
    assert isinstance(oracle, GeometricOracle) and isinstance(oracle, Oracle)
    assert oracle.config.work_side_px == 256 and (oracle.name, oracle.model) == ("geometric", "shape-heuristics/1")
    with pytest.raises(ConfigError, match="Available options: .*work_side_px"):
        make_oracle("geometric", wrok_side_px=256)
    assert make_oracle("geometric", picks="best-share").picks == "best-share"
    with pytest.raises(ConfigError, match="along-part"):
        make_oracle("geometric", picks="random")
    with pytest.raises(ConfigError, match="thin_ratio"):
        SegmentationConfig(thin_ratio=2.0)


def test_images_of_any_size_and_a_clear_error_for_others():
    mug = draw("mug", angle=0)
    tiny = cv2.resize(mug.rgb, (48, 36), interpolation=cv2.INTER_AREA)
    big = cv2.resize(mug.rgb, (2560, 1920), interpolation=cv2.INTER_LINEAR)
    assert "handle" in GeometricOracle().describe(big, prompt="")
    assert 0 <= GeometricOracle().select_cell(grid_view(tiny, None, 3, 3, size=(48, 36)), prompt="").cell < 9
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        GeometricOracle().describe(mug.rgb[..., 0], prompt="")


def test_the_method_gives_one_grasp_whatever_the_schedule():
    from reasoner_agent.method.config import MethodConfig
    from reasoner_agent.method.pipeline import predict_grasp

    scene = draw("pan", bg="gradient", noise=6, depth=True, angle=-20)
    grasps = [predict_grasp(scene.rgb, depth=scene.depth, oracle=make_oracle("geometric"),
                            config=MethodConfig(schedule=schedule)) for schedule in ("sequential", "concurrent")]
    assert grasps[0].pixel == grasps[1].pixel and grasps[0].angle_rad == grasps[1].angle_rad
    assert [p.cell for p in grasps[0].picks] == [p.cell for p in grasps[1].picks]
    u, v = (int(round(c)) for c in grasps[0].pixel)
    assert scene.handle_mask[max(v - 6, 0) : v + 7, max(u - 6, 0) : u + 7].any()  # the grasp lands on the handle


@pytest.mark.parametrize("bg", ["uniform", "two-tone"])
def test_an_object_running_off_the_frame_is_still_found(bg):
    # The hammer's shaft leaves the frame on the left: its colour is on the border,
    # yet it is no background.
    scene = draw("hammer", bg=bg, colour=(40, 90, 200), noise=6, angle=0, centre=(110, 260))
    assert scene.handle_mask[:, 0].any()
    oracle = GeometricOracle()
    assert "handle" in oracle.describe(scene.rgb, prompt="")
    for cols, rows in GRIDS:
        view = grid_view(scene.rgb, None, cols, rows)
        assert_on(view, oracle.select_cell(view, prompt="").cell, scene.handle_mask, part="handle")


def test_a_crop_held_in_the_corner_is_read_from_its_frame(monkeypatch):
    # A crop clamped to the top-left corner has the map of a resized whole frame;
    # its round says it is a crop, so it reads the frame's analysis, not its own.
    calls = []
    real = geometric.analyse
    monkeypatch.setattr(geometric, "analyse", lambda *a, **k: calls.append(1) or real(*a, **k))
    scene = draw("hammer", bg="textured", noise=8, angle=-30, centre=(150, 130))
    oracle = GeometricOracle()
    oracle.describe(scene.rgb, prompt="")
    scale = 480 / 260
    corner = np.array([[scale, 0.0, (scale - 1) / 2], [0.0, scale, (scale - 1) / 2]])
    view = grid_view(scene.rgb, None, 5, 5, affine=corner, size=(480, 480), round="crop")
    assert_on(view, oracle.select_cell(view, prompt="").cell, scene.handle_mask, part="handle")
    assert len(calls) == 1


def test_a_new_frame_of_a_moved_object_is_analysed_anew(monkeypatch):
    # Two frames of a still scene but for the object, nudged by 8 px: they look alike
    # (a small mean difference), yet the second frame must get its own analysis.
    calls = []
    real = geometric.analyse
    monkeypatch.setattr(geometric, "analyse", lambda *a, **k: calls.append(1) or real(*a, **k))
    oracle = GeometricOracle()
    for centre in [(300, 240), (308, 244)]:
        scene = draw("mug-top", bg="uniform", noise=4, depth=True, centre=centre, angle=10)
        for cols, rows in GRIDS:
            view = grid_view(scene.rgb, scene.depth, cols, rows)
            assert_on(view, oracle.select_cell(view, prompt="").cell, scene.handle_mask, part="handle")
    assert len(calls) == 2

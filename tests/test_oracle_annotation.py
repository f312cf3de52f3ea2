"""The annotation oracle: ground-truth picks along the annotated part, point
picks on request, seeded noise, clear refusals; and the method fed by it
recovering the annotated axis."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import threading

import cv2
import mujoco
import numpy as np
import pytest

from reasoner_agent.method.pipeline import predict_grasp
from reasoner_agent.oracles import make_oracle
from reasoner_agent.oracles.base import GridView, Oracle, OracleError, PixelAnnotation, SceneHint
from reasoner_agent.oracles.geometric.along_part import MIN_SHARE, PartAxis
from reasoner_agent.oracles.geometric.annotation import AnnotationConfig, AnnotationOracle, part_shares
from shared.annotations import project_annotations
from shared.errors import ConfigError
from shared.messages import FrameRef, GraspAnnotation, Header, Intrinsics, Pose, SimModel

W, H = 640, 480
IDENTITY = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
HINT = SceneHint(annotations=[PixelAnnotation(u=401.3, v=122.8, angle_rad=0.3, label="handle"),
                              PixelAnnotation(u=150.0, v=390.0, angle_rad=-1.0, label="rim")],
                 object_diameter_px=180.0, object_name="mug")
POINT = AnnotationConfig(part_length_rel=0.0)  # every pick on the annotated centre


def view(cols: int, rows: int, *, affine=IDENTITY, size=(W, H), hint: SceneHint | None = HINT,
         index: int = 0) -> GridView:
    xs, ys = -0.5 + np.arange(cols + 1) * size[0] / cols, -0.5 + np.arange(rows + 1) * size[1] / rows
    cells = np.array([[(xs[c], ys[r]), (xs[c + 1], ys[r]), (xs[c + 1], ys[r + 1]), (xs[c], ys[r + 1])]
                      for r in range(rows) for c in range(cols)])
    back = cv2.invertAffineTransform(np.asarray(affine, float))
    blank = np.zeros((size[1], size[0], 3), np.uint8)
    return GridView(image=blank, raw=blank, depth=None, cols=cols, rows=rows, view_from_original=np.asarray(affine, float),
                    cells_px=cells @ back[:, :2].T + back[:, 2], hint=hint, index=index)


def cell_of(u: float, v: float, grid: GridView, size=(W, H)) -> int:
    """The cell of an original pixel, by arithmetic in view pixels (not by polygon tests)."""
    x, y = grid.view_from_original @ np.array([u, v, 1.0])
    col = int(np.floor((x + 0.5) / (size[0] / grid.cols)))
    row = int(np.floor((y + 0.5) / (size[1] / grid.rows)))
    return row * grid.cols + col


@pytest.mark.parametrize("cols,rows", [(3, 3), (4, 7), (6, 5), (9, 9)])
def test_point_pick_is_the_cell_of_the_primary_annotation(cols, rows):
    grid = view(cols, rows)
    answer = AnnotationOracle(POINT).select_cell(grid, prompt="")
    assert answer.cell == cell_of(401.3, 122.8, grid)
    assert "handle" in answer.explanation and "lies in this cell" in answer.explanation


def test_pick_in_a_turned_crop():
    angle, scale = 0.6, 2.0
    c, s = np.cos(angle), np.sin(angle)
    linear = scale * np.array([[c, s], [-s, c]])
    affine = np.hstack([linear, (np.array([239.5, 239.5]) - linear @ np.array([380.0, 140.0]))[:, None]])
    grid = view(5, 5, affine=affine, size=(480, 480))
    assert AnnotationOracle(POINT).select_cell(grid, prompt="").cell == cell_of(401.3, 122.8, grid, size=(480, 480))


def test_centre_outside_the_view_gives_the_nearest_cell():
    affine = np.array([[2.0, 0.0, -100.0], [0.0, 2.0, -500.0]])  # a crop of the lower left, below the handle
    for config in (POINT, AnnotationConfig()):  # neither the centre nor the part it lies on is in view
        answer = AnnotationOracle(config).select_cell(view(4, 4, affine=affine, size=(640, 480)), prompt="")
        assert answer.cell == 3  # top right: the cell nearest to (401, 123)
        assert "outside this view" in answer.explanation


def test_index_picks_another_annotation_and_is_checked():
    grid = view(6, 6)
    point = AnnotationConfig(index=1, part_length_rel=0.0)
    assert AnnotationOracle(point).select_cell(grid, prompt="").cell == cell_of(150.0, 390.0, grid)
    with pytest.raises(OracleError, match="2 visible annotation"):
        AnnotationOracle(AnnotationConfig(index=2)).select_cell(grid, prompt="")
    with pytest.raises(ConfigError, match="index"):
        AnnotationConfig(index=-1)


def test_without_hint_it_refuses_and_says_why():
    oracle = AnnotationOracle()
    with pytest.raises(OracleError, match="only works in simulation"):
        oracle.select_cell(view(3, 3, hint=None), prompt="")
    with pytest.raises(OracleError, match="only works in simulation"):
        oracle.describe(np.zeros((4, 4, 3), np.uint8), prompt="")


def test_describe_names_the_object_and_its_grasps():
    sentence = AnnotationOracle().describe(np.zeros((4, 4, 3), np.uint8), prompt="", hint=HINT)
    assert sentence == "A mug, to be grasped by its handle or rim."


def test_noise_is_seeded_per_view_and_scaled():
    grids = [view(c, r) for c in range(3, 10) for r in range(3, 10)]
    exact = [cell_of(401.3, 122.8, g) for g in grids]

    def answers(**cfg) -> list[int]:
        oracle = AnnotationOracle(AnnotationConfig(part_length_rel=0.0, **cfg))
        return [oracle.select_cell(g, prompt="").cell for g in grids]

    assert answers(noise_px=0.0) == exact
    noisy = answers(noise_px=60.0, seed=1)
    assert noisy == answers(noise_px=60.0, seed=1)  # same seed, same answers
    assert noisy != answers(noise_px=60.0, seed=2)
    assert sum(a != b for a, b in zip(noisy, exact)) > len(grids) // 4
    # noise_rel is a fraction of the object's diameter: 0.5 × 180 px moves as far as 90 px would.
    assert sum(a != b for a, b in zip(answers(noise_rel=0.5, seed=3), exact)) > len(grids) // 4


def test_noisy_answers_do_not_depend_on_the_order_of_asking():
    grids = [view(c, r) for c in range(3, 10) for r in (3, 8)]
    oracle = AnnotationOracle(AnnotationConfig(noise_px=40.0, seed=7))
    sequential = [oracle.select_cell(g, prompt="").cell for g in reversed(grids)][::-1]
    concurrent = [None] * len(grids)

    def ask(i: int) -> None:
        concurrent[i] = oracle.select_cell(grids[i], prompt="").cell

    threads = [threading.Thread(target=ask, args=(i,)) for i in range(len(grids))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert concurrent == sequential


def test_registry_builds_it():
    oracle = make_oracle("annotation", index=1, noise_px=2.0, seed=3)
    assert isinstance(oracle, AnnotationOracle) and isinstance(oracle, Oracle)
    assert oracle.config == AnnotationConfig(index=1, noise_px=2.0, seed=3)
    with pytest.raises(ConfigError):
        make_oracle("annotation", noise=2.0)


def test_projected_simulation_annotation_picks_the_rendered_marker():
    """From a MuJoCo scene to a pick: project the annotation, pick its cell, and
    find the rendered marker at the annotated point inside that cell."""
    xml = f"""<mujoco><visual><global offwidth="{W}" offheight="{H}"/></visual><worldbody>
      <light pos="0 0 2"/><geom type="plane" size="1 1 0.01" rgba="0.4 0.4 0.4 1"/>
      <camera name="top" pos="0.1 -0.2 0.7" xyaxes="1 0.2 0 -0.15 0.9 0.4" fovy="50"/>
      <body name="tool" pos="0.05 0.02 0.03" euler="0 0 40"><freejoint/>
        <geom type="box" size="0.1 0.02 0.02" rgba="0.2 0.6 0.2 1"/>
        <geom name="marker" type="sphere" size="0.006" pos="-0.07 0 0.02" rgba="1 0 0 1" contype="0" conaffinity="0"/>
      </body></worldbody></mujoco>"""
    sim = SimModel(header=Header(), world="w", model_id="tool-1", mjcf=xml, object_name="tool", object_body="tool",
                   annotations=[GraspAnnotation(center=(-0.07, 0.0, 0.02), axis=(1.0, 0.0, 0.0), width_m=0.04,
                                                label="grip")])
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, H, W) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, "top")
        seg = renderer.render()[..., 0]
    cam = model.camera("top").id
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, data.cam_xmat[cam])
    f = (H / 2) / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    frame = FrameRef(camera="top", header=Header(), intrinsics=Intrinsics(fx=f, fy=f, cx=W / 2, cy=H / 2),
                     T_world_camera=Pose(p=tuple(data.cam_xpos[cam]), q_wxyz=tuple(quat)), width=W, height=H)
    hint = project_annotations(sim, data.qpos.copy(), frame)
    oracle = AnnotationOracle(POINT)
    assert oracle.describe(np.zeros((H, W, 3), np.uint8), prompt="", hint=hint) == "A tool, to be grasped by its grip."
    rows, cols = np.nonzero(seg == model.geom("marker").id)
    for c, r in [(3, 3), (7, 5), (9, 9)]:
        grid = view(c, r, hint=hint)
        assert oracle.select_cell(grid, prompt="").cell == cell_of(cols.mean(), rows.mean(), grid)


def test_picks_along_the_part_show_it_and_spread_along_its_axis():
    grids = [view(c, r, index=i) for i, (c, r) in enumerate((c, r) for c in range(5, 10) for r in range(5, 10))]
    oracle = AnnotationOracle(AnnotationConfig(aim="along"))
    part = PartAxis(centre=(401.3, 122.8), direction=(np.cos(0.3), np.sin(0.3)), length=0.5 * 180.0)
    centres = []
    for g in grids:
        answer = oracle.select_cell(g, prompt="")
        shares = part_shares(g.cells_px, part)
        assert shares[answer.cell] >= MIN_SHARE * shares.max() > 0  # a cell that shows the part
        assert "of the annotated grasp part (handle)" in answer.explanation
        centres.append(g.cells_px[answer.cell].mean(axis=0))
    centres = np.array(centres)
    eigval, eigvec = np.linalg.eigh(np.cov((centres - centres.mean(axis=0)).T))
    angle = np.arctan2(eigvec[1, 1], eigvec[0, 1])
    assert abs((angle - 0.3 + np.pi / 2) % np.pi - np.pi / 2) < np.radians(10)
    assert eigval[1] > 6 * eigval[0]  # spread along the axis, not across it
    assert np.hypot(*(centres.mean(axis=0) - (401.3, 122.8))) < 25  # still centred on the annotation
    aimed = np.array([grids[i].cells_px[AnnotationOracle().select_cell(grids[i], prompt="").cell].mean(axis=0)
                      for i in range(len(grids))])
    # The default aims each pick at its own point: centred on the annotation far closer.
    assert np.hypot(*(aimed.mean(axis=0) - (401.3, 122.8))) < 0.7 * np.hypot(*(centres.mean(axis=0) - (401.3, 122.8)))
    point = AnnotationOracle(POINT)
    assert len({point.select_cell(g, prompt="").cell for g in grids[:3]}) == 1  # point picks: one spot
    with pytest.raises(ConfigError, match="part_length_rel"):
        AnnotationConfig(part_length_rel=3.0)


def handle_scene(angle_deg: float, *, centre=(330.0, 250.0), length=200.0) -> np.ndarray:
    """A dark handle ``length`` px long at ``angle_deg`` (x right, y down) on a pale table."""
    rgb = np.full((H, W, 3), (205, 200, 190), np.uint8)
    box = cv2.boxPoints((centre, (length, 0.14 * length), angle_deg))
    cv2.fillPoly(rgb, [np.round(box).astype(np.int32)], (60, 40, 30))
    return rgb


def axis_errors_deg(config: AnnotationConfig) -> tuple[np.ndarray, np.ndarray]:
    """|θ − the annotated axis| (deg) of the whole method, and the grasp pixel's distance
    to the annotated centre (px), for a handle turned every 10°."""
    errors, gaps = [], []
    for angle_deg in range(-85, 90, 10):
        # A handle 200 px long on an object 300 px across; the annotation's part is 0.5 × 300 px.
        hint = SceneHint(annotations=[PixelAnnotation(u=330.0, v=250.0, angle_rad=np.radians(angle_deg),
                                                      label="handle")], object_diameter_px=300.0, object_name="pan")
        grasp = predict_grasp(handle_scene(angle_deg), oracle=AnnotationOracle(config), hint=hint)
        gaps.append(np.hypot(grasp.pixel[0] - 330.0, grasp.pixel[1] - 250.0))
        errors.append(abs((grasp.angle_rad - np.radians(angle_deg) + np.pi / 2) % np.pi - np.pi / 2))
    return np.degrees(errors), np.array(gaps)


def test_the_method_recovers_the_annotated_axis():
    # Coarse grids put a few centres off the axis whatever the picks, so single turns
    # may miss by more; over every turn the axis comes out, as the paper's ~19° MAE says.
    errors, gaps = axis_errors_deg(AnnotationConfig())
    assert errors.mean() < 12.0 and np.median(errors) < 10.0, np.round(errors, 1)
    assert gaps.max() < 0.2 * 300.0  # and the grasp stays on the part
    # Picks on one spot leave the axis to the grid: no better than chance (45° on average).
    assert axis_errors_deg(POINT)[0].mean() > 30.0

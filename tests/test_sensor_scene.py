"""The realistic sensor (noise ∝ z², holes at edges and on dark surfaces, misregistration, blur) and the
textured room (wood or cloth table, lighting drawn from the seed); both off by default."""

from __future__ import annotations

import numpy as np
import pytest

from arm_agent.world import World, WorldConfig
from camera_agent.render import RenderConfig, SceneRenderer, load_model
from camera_agent.sensor import SensorConfig, apply_sensor, depth_sigma_m
from shared.errors import ConfigError

REALISTIC = SensorConfig(kind="realistic")


def _step_scene(near_m: float = 0.8, far_m: float = 1.0):
    """A flat far plane with a near square in the middle, mid-grey (neither dark nor shiny)."""
    depth = np.full((120, 160), far_m, np.float32)
    depth[40:80, 60:100] = near_m
    return np.full((120, 160, 3), 128, np.uint8), depth


def test_ideal_sensor_is_the_render_itself():
    rgb, depth = _step_scene()
    out_rgb, out_depth = apply_sensor(rgb, depth, config=SensorConfig(), stamp_ns=5)
    assert out_rgb is rgb and out_depth is depth


def test_depth_noise_grows_with_the_square_of_the_distance():
    sigma_1, sigma_2 = (float(depth_sigma_m(np.float32(z), config=REALISTIC, width_px=640)) for z in (1.0, 2.0))
    assert sigma_2 / sigma_1 == pytest.approx(4.0)
    assert 0.003 < sigma_1 < 0.007  # a D435 at 1 m: a few millimetres
    rgb = np.full((200, 200, 3), 128, np.uint8)
    measured = []
    for z in (1.0, 2.0):
        out = apply_sensor(rgb, np.full((200, 200), z, np.float32), config=REALISTIC, stamp_ns=1)[1][10:-10, 10:-10]
        measured.append(float(np.std(out[out > 0])))
    assert measured[1] / measured[0] == pytest.approx(4.0, rel=0.15)


def test_holes_at_depth_edges_and_on_dark_surfaces_and_a_shift():
    rgb, depth = _step_scene()
    _, out = apply_sensor(rgb, depth, config=REALISTIC, stamp_ns=3)
    dx, dy = REALISTIC.shift_px
    # The near square's edge (shifted by the misregistration) is a band of holes; its inside is measured.
    assert (out[40 + dy:80 + dy, 60 + dx] == 0).mean() > 0.9
    assert (out[50 + dy:70 + dy, 70 + dx:90 + dx] > 0).mean() > 0.95
    dark = rgb.copy()
    dark[:, :80] = 10
    _, out_dark = apply_sensor(dark, depth, config=REALISTIC, stamp_ns=3)
    assert (out_dark[:, 5:50] == 0).mean() > 0.5 > (out_dark[:, 110:150] == 0).mean()
    # Same frame, same noise: reproducible.
    assert np.array_equal(out, apply_sensor(rgb, depth, config=REALISTIC, stamp_ns=3)[1])


def test_sensor_config_rejects_what_is_not_a_sensor():
    with pytest.raises(ConfigError, match="ideal, realistic"):
        SensorConfig(kind="kinect")


def test_textured_room_gives_the_table_a_texture_and_seeded_lights():
    with pytest.raises(ConfigError, match="plain, textured"):
        WorldConfig(room="marble")
    worlds = [World(WorldConfig(room="textured"), seed=s, object_name="mug") for s in (1, 2)]
    assert World(WorldConfig(), seed=1, object_name="mug").model.ntex == 0  # plain: as it always was
    for world in worlds:
        assert world.model.ntex == 1 and any(k.startswith("table_") for k in world.to_sim_model("cell").assets)
    assert not np.allclose(worlds[0].model.light_pos, worlds[1].model.light_pos)
    sim = worlds[0].to_sim_model("cell")
    with SceneRenderer(load_model(sim.mjcf, assets=sim.assets), RenderConfig(camera="overhead")) as renderer:
        renderer.set_state(worlds[0].qpos)
        table = renderer.render().rgb[:60, :200].reshape(-1, 3).astype(float)
    assert table.std(axis=0).max() > 8  # grain or weave, not one flat colour

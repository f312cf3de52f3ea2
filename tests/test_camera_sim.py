"""The MuJoCo camera loop on a real bus: it renders the latest SimState only,
picks up a model change, and waits (logging it) when no state comes."""

from __future__ import annotations

import logging
import threading

import numpy as np
import pytest

from camera_agent import fake_world
from camera_agent.agent import CameraConfig
from camera_agent.render import RenderConfig
from camera_agent.sim_camera import SimCamera, SimCameraConfig
from shared.images import decode_depth_m
from shared.messages import Header, RgbdFrame, SimModel
from shared.session import AgentRuntime
from tests.helpers.inbox import Inbox
from tests.helpers.sim_world import WORLD, World, put_until_seen

W, H = 160, 120
# A second scene: the same table, a taller box and a second free body (so nq changes too).
TALL_SCENE = fake_world.SCENE_XML.replace(
    f'size="{fake_world.BOX_HALF} {fake_world.BOX_HALF} {fake_world.BOX_HALF}"',
    f'size="{fake_world.BOX_HALF} {fake_world.BOX_HALF} {2 * fake_world.BOX_HALF}"').replace(
    "</worldbody>", '<body name="extra" pos="0.4 0.3 0.5"><freejoint/><geom type="sphere" size="0.02"/></body>'
                    "</worldbody>")


@pytest.fixture
def camera(client_settings):
    """A SimCamera running on its own thread and session; yields (camera, runtime)."""
    config = CameraConfig(camera="overhead", rate_hz=20.0)
    sim = SimCameraConfig(world=WORLD, render=RenderConfig(camera="overhead", width=W, height=H), fetch_timeout_s=5)
    with AgentRuntime(role="camera", ident="test", settings=client_settings, handle_signals=False) as rt, \
            SimCamera(rt, config, sim) as cam:
        thread = threading.Thread(target=cam.run, name="sim-camera")
        thread.start()
        yield cam, rt
        rt.stop.set()
        thread.join(10)
        assert not thread.is_alive()


@pytest.fixture
def world(client_session):
    from shared.keys import Keys

    w = World(client_session, Keys())
    yield w
    w.close()


def _centre_depth(frame: RgbdFrame) -> float:
    depth = decode_depth_m(frame.depth)
    return float(depth[H // 2 - 10: H // 2 + 10, W // 2 - 10: W // 2 + 10].min())  # nearest thing near the axis


def _box_qpos(z_bottom: float) -> np.ndarray:
    return np.array([0.0, 0.0, z_bottom + fake_world.BOX_HALF, 1.0, 0.0, 0.0, 0.0])


def test_only_the_latest_state_is_rendered(camera, world, client_session):
    cam, rt = camera
    frames = Inbox(client_session, rt.keys.camera_rgbd("overhead"), RgbdFrame)
    put_until_seen(world, frames, _box_qpos(fake_world.TABLE_TOP_Z), stamp_ns=0)  # the camera is listening
    rendered_before = cam.rendered
    states = 300
    for i in range(1, states + 1):
        world.put_state(_box_qpos(fake_world.TABLE_TOP_Z + 0.0005 * i), stamp_ns=i)
    _, last, _ = frames.wait_for(lambda _k, f, _s: f.header.stamp_ns == states, timeout_s=30)
    frames.close()
    # The last frame shows the last state: the box top 0.15 m above the table.
    top = fake_world.TABLE_TOP_Z + 0.0005 * states + 2 * fake_world.BOX_HALF
    assert _centre_depth(last) == pytest.approx(fake_world.OVERHEAD_Z - top, abs=0.002)
    assert cam.rendered - rendered_before < states / 3, "the camera rendered a backlog instead of the latest state"


def test_a_model_change_is_fetched_and_rendered(camera, world, client_session):
    _, rt = camera
    frames = Inbox(client_session, rt.keys.camera_rgbd("overhead"), RgbdFrame)
    first = put_until_seen(world, frames, _box_qpos(fake_world.TABLE_TOP_Z), stamp_ns=1)
    assert _centre_depth(first) == pytest.approx(fake_world.OVERHEAD_Z - fake_world.TABLE_TOP_Z
                                                 - 2 * fake_world.BOX_HALF, abs=0.002)
    world.model = SimModel(header=Header(), world=WORLD, model_id="tall", mjcf=TALL_SCENE)
    qpos = np.concatenate([_box_qpos(fake_world.TABLE_TOP_Z) + [0, 0, fake_world.BOX_HALF, 0, 0, 0, 0],
                           [0.4, 0.3, 0.5, 1, 0, 0, 0]])
    second = put_until_seen(world, frames, qpos, stamp_ns=2)
    frames.close()
    assert _centre_depth(second) == pytest.approx(fake_world.OVERHEAD_Z - fake_world.TABLE_TOP_Z
                                                  - 4 * fake_world.BOX_HALF, abs=0.002)
    assert world.queries == 2


class _Waiter(logging.Handler):
    def __init__(self, text: str) -> None:
        super().__init__()
        self.text, self.seen = text, threading.Event()

    def emit(self, record: logging.LogRecord) -> None:
        if self.text in record.getMessage():
            self.seen.set()


def test_no_state_is_logged_not_fatal(client_settings):
    waiter = _Waiter(f"waiting for oracle/sim/{WORLD}/state")
    logging.getLogger("oracle.camera").addHandler(waiter)
    try:
        config = CameraConfig(camera="overhead", rate_hz=5.0)
        sim = SimCameraConfig(world=WORLD, render=RenderConfig(camera="overhead", width=W, height=H))
        with AgentRuntime(role="camera", ident="idle", settings=client_settings, handle_signals=False) as rt:
            thread = threading.Thread(target=SimCamera(rt, config, sim).run)
            thread.start()
            assert waiter.seen.wait(15), "no 'waiting for ...' line in the log"
            assert thread.is_alive()
            rt.stop.set()
            thread.join(10)
    finally:
        logging.getLogger("oracle.camera").removeHandler(waiter)
    assert not thread.is_alive()


def test_a_local_scene_file_needs_no_model_query(client_settings, world, client_session, tmp_path):
    scene = tmp_path / "scene.xml"
    scene.write_text(fake_world.SCENE_XML)
    config = CameraConfig(camera="hand", rate_hz=20.0)
    sim = SimCameraConfig(world=WORLD, scene_path=str(scene), render=RenderConfig(camera="hand", width=W, height=H))
    with AgentRuntime(role="camera", ident="local", settings=client_settings, handle_signals=False) as rt:
        frames = Inbox(client_session, rt.keys.camera_rgbd("hand"), RgbdFrame)
        with SimCamera(rt, config, sim) as cam:
            thread = threading.Thread(target=cam.run)
            thread.start()
            try:
                frame = put_until_seen(world, frames, _box_qpos(fake_world.TABLE_TOP_Z), stamp_ns=7)
            finally:
                rt.stop.set()
                thread.join(10)
                frames.close()
            assert not thread.is_alive()
            cam.close()  # run() released the renderer on its way out; closing again is harmless
    assert world.queries == 0
    assert (frame.camera, frame.world, frame.rgb.width, frame.rgb.height) == ("hand", WORLD, W, H)
    assert (decode_depth_m(frame.depth) > 0).mean() > 0.5  # the hand camera sees the table and floor

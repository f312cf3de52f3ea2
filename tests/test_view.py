"""``oracle-grasp view`` against an independent Foxglove WebSocket client
(tests/helpers/foxglove_client.py, written from the protocol) over real
WebSockets and real Zenoh sessions on loopback."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import cv2
import mujoco
import numpy as np
import pytest
import zenoh

from shared import codec
from shared.clients.launcher import free_port
from shared.clients.view import View, ViewConfig
from shared.clients.view_cli import main as view_main
from shared.keys import Keys
from shared.messages import ArmCommand, ArmState, Header, Image, Pose, RgbdFrame, Trajectory
from shared.session import ZenohSettings, open_session
from tests.helpers.foxglove_client import FoxgloveClient
from tests.helpers.processes import REPO, agent_env
from tests.helpers.samples import INTR, POSE, all_messages, rgbd_frame

KEYS = Keys()
FRAME_KEY = KEYS.camera_rgbd("overhead")


@pytest.fixture
def bus():
    """Two peer sessions on loopback: ``cell`` (the publishers) and ``view`` (the view's own)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open_session(ZenohSettings(listen=(endpoint,))) as cell, \
            open_session(ZenohSettings(connect=(endpoint,))) as view:
        yield cell, view, endpoint


def put(session: zenoh.Session, key: str, msg) -> None:
    session.put(key, codec.encode(msg), encoding=codec.zenoh_encoding(msg))


def frame(seq: int, *, width: int = 64, height: int = 48) -> RgbdFrame:
    rgb = np.full((height, width, 3), seq % 256, np.uint8)
    depth = np.full((height, width), 0.5 + seq * 1e-3, np.float32)
    return RgbdFrame(header=Header(seq=seq, stamp_ns=seq * 33_000_000, wall_ns=time.time_ns()), camera="overhead",
                     world="cell", intrinsics=INTR, T_world_camera=POSE,
                     rgb=Image(encoding="rgb8", width=width, height=height, data=rgb.tobytes()),
                     depth=Image(encoding="depth_f32_m", width=width, height=height, data=depth.tobytes()))


EXPECTED_SCHEMAS = {
    "/oracle/camera/overhead/rgbd/rgb": ("foxglove.RawImage", "protobuf"),
    "/oracle/camera/overhead/rgbd/depth": ("foxglove.RawImage", "protobuf"),
    "/oracle/camera/overhead/rgbd/calibration": ("foxglove.CameraCalibration", "protobuf"),
    "/oracle/viz/overhead/grasp": ("foxglove.CompressedImage", "protobuf"),
    "/oracle/grasp/overhead/annotations": ("foxglove.ImageAnnotations", "protobuf"),
    "/oracle/grasp/overhead/pose": ("foxglove.PoseInFrame", "protobuf"),
    "/oracle/arm/panda/state/joints": ("foxglove.JointStates", "protobuf"),
    "/oracle/arm/panda/trajectory/plan": ("oracle.TrajectoryPlot", "json"),
    "/tf": ("foxglove.FrameTransforms", "protobuf"),
    "/log": ("foxglove.Log", "protobuf"),
}


def test_every_stream_is_advertised_with_foxglove_schemas_and_decodes(bus):
    cell, session, _ = bus
    first = {}
    for m in all_messages():
        first.setdefault(m.SCHEMA, m)
    grasp, plan, result = first["oracle.Grasp"], first["oracle.Trajectory"], first["oracle.PickResult"]
    state = ArmState(header=Header(stamp_ns=7), arm="panda", q=tuple(0.1 * i for i in range(7)), gripper_width_m=0.08,
                     T_world_ee=Pose(p=(0.4, 0.1, 0.3)))
    overlay = cv2.imencode(".jpg", np.zeros((48, 64, 3), np.uint8))[1].tobytes()
    with View(session, config=ViewConfig(port=0, max_image_rate_hz=0), keys=KEYS) as view, \
            FoxgloveClient(f"ws://127.0.0.1:{view.port}") as viewer:
        def put_all() -> None:  # a topic is advertised by its first message: put until every one has arrived
            put(cell, FRAME_KEY, rgbd_frame())
            put(cell, KEYS.grasp("overhead"), grasp)
            put(cell, KEYS.arm_state("panda"), state)
            put(cell, KEYS.arm_trajectory("panda"), plan)
            put(cell, KEYS.arm_result("panda"), result)
            put(cell, KEYS.arm_command("panda"), ArmCommand(header=Header(), command="home"))
            cell.put(KEYS.viz_grasp("overhead"), overlay, encoding="image/jpeg")
            cell.put(KEYS.grasp("overhead"), b"\x00not msgpack", encoding=codec.zenoh_encoding(grasp))

        state_seen = wait_while_putting(viewer, put_all, lambda s: set(EXPECTED_SCHEMAS) <= set(s.messages))
        assert viewer.subprotocol == "foxglove.sdk.v1"
        assert state_seen.server_info["name"] == "oracle-grasp"
        for topic, (schema, encoding) in EXPECTED_SCHEMAS.items():
            channel = state_seen.channels[topic]
            assert (channel["schemaName"], channel["encoding"]) == (schema, encoding), topic
        assert view.stats.converted.malformed >= 1  # the garbage grasp: counted, and the view went on
        # A viewer that connects between picks gets the last grasp and plan at once, with nothing new put.
        latched = {"/oracle/grasp/overhead/annotations", "/oracle/grasp/overhead/pose", "/oracle/viz/overhead/grasp",
                   "/oracle/arm/panda/trajectory/plan"}
        with FoxgloveClient(f"ws://127.0.0.1:{view.port}", topics=latched) as late:
            late_seen = late.wait_for(lambda s: latched <= set(s.messages))
        assert late_seen.messages["/oracle/grasp/overhead/pose"][0].message.pose.position.z == \
            pytest.approx(grasp.p_camera[2])

    got = {topic: items[-1].message for topic, items in state_seen.messages.items()}
    raw = got["/oracle/camera/overhead/rgbd/rgb"]
    assert (raw.width, raw.height, raw.encoding, raw.data) == (64, 48, "rgb8", rgbd_frame().rgb.data)
    assert raw.frame_id == "overhead_optical"
    depth = np.frombuffer(got["/oracle/camera/overhead/rgbd/depth"].data, "<f4")
    assert depth[1] == pytest.approx(0.75)
    assert got["/oracle/viz/overhead/grasp"].data == overlay
    annotations = got["/oracle/grasp/overhead/annotations"]
    assert (annotations.circles[1].position.x, annotations.circles[1].position.y) == grasp.refined_pixel
    pose = got["/oracle/grasp/overhead/pose"]
    assert (pose.frame_id, pose.pose.position.z) == ("hand_optical", pytest.approx(grasp.p_camera[2]))
    joints = got["/oracle/arm/panda/state/joints"]
    assert [j.position for j in joints.joints] == pytest.approx([*state.q, 0.04, 0.04])
    assert got["/oracle/arm/panda/trajectory/plan"]["joint1"] == pytest.approx(list(plan.q[:, 0]))
    lines = {item.message.message for item in state_seen.messages["/log"]}
    assert {"pick succeeded: mug, lifted 10.0 cm [request r-1]", "command home"} <= lines
    children = {t.child_frame_id for item in state_seen.messages["/tf"] for t in item.message.transforms}
    assert {"overhead", "overhead_optical", "grasp_hand", "panda_ee"} <= children


def wait_while_putting(viewer: FoxgloveClient, put_all, predicate, timeout_s: float = 10.0):
    deadline = time.monotonic() + timeout_s
    while True:
        put_all()
        try:
            return viewer.wait_for(predicate, timeout_s=0.2)
        except TimeoutError:
            if time.monotonic() > deadline:
                raise


class Camera:
    """Puts frames at ``rate_hz`` from a thread of its own, as the camera agent does
    (a declared publisher, congestion control DROP), and keeps the times it made."""

    def __init__(self, session: zenoh.Session, *, rate_hz: float, frames: int, size=(320, 240)) -> None:
        self._pub = session.declare_publisher(FRAME_KEY, congestion_control=zenoh.CongestionControl.DROP)
        self._encoding = codec.zenoh_encoding(frame(0))
        self.rate_hz, self.frames, self.size = rate_hz, frames, size
        self.put_times: list[float] = []
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> "Camera":
        self._thread.start()
        return self

    def join(self) -> None:
        self._thread.join(30)
        self._pub.undeclare()

    def achieved_hz(self) -> float:
        return (len(self.put_times) - 1) / (self.put_times[-1] - self.put_times[0])

    def _run(self) -> None:
        start = time.monotonic()
        for i in range(self.frames):
            # A camera's clock, not a synchronisation: the next frame is due at start + i / rate.
            delay = start + i / self.rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            payload = codec.encode(frame(i + 1, width=self.size[0], height=self.size[1]))  # pixels = its number
            self._pub.put(payload, encoding=self._encoding)
            self.put_times.append(time.monotonic())


def test_images_keep_the_camera_rate_and_a_slow_stalled_or_vanished_viewer_never_slows_the_cell(bus):
    cell, session, endpoint = bus
    rgb_topic = "/oracle/camera/overhead/rgbd/rgb"
    rate_hz, frames = 30.0, 90
    reasoner_got = []  # another subscriber of the same frames, on its own session: the rest of the cell
    with open_session(ZenohSettings(connect=(endpoint,))) as other:
        other.declare_subscriber(FRAME_KEY, lambda s: reasoner_got.append(time.monotonic()))
        with View(session, config=ViewConfig(port=0, max_image_rate_hz=0, backlog=8), keys=KEYS) as view:
            url = f"ws://127.0.0.1:{view.port}"
            # A frame advertises the topics; the first puts can precede the view's subscription reaching the cell.
            put_until(lambda: put(cell, FRAME_KEY, frame(0, width=320, height=240)),
                      lambda: view.stats.converted.exported[rgb_topic] > 0)
            with FoxgloveClient(url, topics={rgb_topic}) as fast, \
                    FoxgloveClient(url, topics={rgb_topic}, read_delay_s=0.1,
                                   receive_buffer_bytes=64 * 1024) as slow, \
                    FoxgloveClient(url, read_delay_s=3600.0) as stalled:  # reads one message, then never again
                leaving = FoxgloveClient(url, topics={rgb_topic}).__enter__()
                for viewer in (fast, slow, stalled, leaving):
                    viewer.wait_for(lambda s: rgb_topic in s.channels)
                wait_until(lambda: view.viewers() == 4)
                base = view.mailbox.received[FRAME_KEY]
                camera = Camera(cell, rate_hz=rate_hz, frames=frames).start()
                leaving.wait_for(lambda s: len(s.messages[rgb_topic]) >= 5)
                leaving.__exit__(None, None, None)  # a viewer closes Foxglove mid-stream
                camera.join()
                last = lambda s: any(r.message.data[0] == frames for r in s.messages[rgb_topic])  # noqa: E731
                fast.wait_for(last)
                slow.wait_for(last)  # the newest frame always comes through: the server drops the oldest
                received = view.mailbox.received[FRAME_KEY] - base
    # The cell's side: the camera kept its rate, every frame reached the view's session and the other subscriber.
    assert camera.achieved_hz() == pytest.approx(rate_hz, rel=0.1)
    assert received >= 0.95 * frames and len(reasoner_got) >= 0.95 * frames
    # The fast viewer: the camera's frames, minus what the view skipped to stay current (a loaded machine makes it
    # skip more), and current to the end: its last frame came within 2 s of the camera's last put.
    fast_times = [r.arrived_s for r in fast.state.messages[rgb_topic] if r.arrived_s >= camera.put_times[0]]
    assert len(fast_times) >= 0.6 * frames
    assert fast_times[-1] - camera.put_times[-1] < 2.0
    # The slow one (10 messages/s) lost frames it could not take (the server dropped its oldest), and only it did.
    slow_numbers = {r.message.data[0] for r in slow.state.messages[rgb_topic]} & set(range(1, frames + 1))
    assert len(slow_numbers) < 0.8 * frames


def test_the_scene_shows_as_3d_primitives_and_the_bodies_as_transforms(bus):
    from arm_agent.world import World

    cell, session, _ = bus
    world = World(seed=0)
    model, state = world.to_sim_model("cell"), world.to_sim_state("cell")
    q = np.linspace(world.data.qpos[:7], world.data.qpos[:7] + 0.3, 50)
    plan = Trajectory(header=Header(), arm="panda", t_s=np.linspace(0, 1, 50), q=q, gripper_width_m=np.zeros(50))
    path_topic = "/oracle/arm/panda/trajectory/path"
    with View(session, config=ViewConfig(port=0, scene=True), keys=KEYS) as view, \
            FoxgloveClient(f"ws://127.0.0.1:{view.port}", topics={"/scene", "/tf", path_topic}) as viewer:
        def put_all() -> None:  # the arm puts its model once per scene, then states, and a plan before each motion
            put(cell, KEYS.sim_model("cell"), model)
            put(cell, KEYS.sim_state("cell"), state)
            put(cell, KEYS.arm_trajectory("panda"), plan)

        seen = wait_while_putting(viewer, put_all, lambda s: s.messages["/scene"] and s.messages["/tf"] and
                                  s.messages[path_topic])
    assert (seen.channels["/scene"]["schemaName"], seen.channels["/scene"]["encoding"]) == \
        ("foxglove.SceneUpdate", "protobuf")
    entity = seen.messages["/scene"][-1].message.entities[0]
    assert entity.frame_id == "world" and len(entity.cubes) + len(entity.cylinders) + len(entity.spheres) >= 10
    bodies = {t.child_frame_id: t for t in seen.messages["/tf"][-1].message.transforms}
    hand = bodies["cell/hand"]
    p_hand = world.data.xpos[mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, "hand")]
    assert (hand.translation.x, hand.translation.y, hand.translation.z) == pytest.approx(tuple(p_hand), abs=1e-6)
    line = seen.messages[path_topic][-1].message.entities[0].lines[0]
    data = mujoco.MjData(world.model)
    data.qpos[:] = state.qpos
    data.qpos[:7] = q[-1]
    mujoco.mj_kinematics(world.model, data)
    tcp = data.site_xpos[mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, "tcp")]
    assert len(line.points) == 50
    assert (line.points[-1].x, line.points[-1].y, line.points[-1].z) == pytest.approx(tuple(tcp), abs=1e-6)


def test_the_command_serves_only_the_streams_asked_for_at_the_rate_asked_for(bus, capsys):
    cell, session, endpoint = bus
    proc = subprocess.Popen(
        [sys.executable, "-m", "shared.cli", "view", "--port", "0", "--connect", endpoint, "-q",
         "--keys", "oracle/camera/**", "oracle/arm/**", "--exclude", "oracle/arm/*/state", "--no-depth",
         "--max-image-rate", "5"],
        cwd=REPO, env=agent_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()  # blocks until the view is up (or EOF if it died)
        assert line.startswith("view ready: in Foxglove, Open connection → Foxglove WebSocket → ws://127.0.0.1:"), \
            line + proc.stderr.read()
        url = line.split()[-1]
        rgb_topic = "/oracle/camera/overhead/rgbd/rgb"
        grasp = next(m for m in all_messages() if m.SCHEMA == "oracle.Grasp")
        state = ArmState(header=Header(), arm="panda", q=(0.0,) * 7)

        def put_each() -> None:  # kept out: grasps (--keys) and arm states (--exclude)
            for key, msg in ((FRAME_KEY, frame(0)), (KEYS.grasp("overhead"), grasp), (KEYS.arm_state("panda"), state),
                             (KEYS.arm_command("panda"), ArmCommand(header=Header(), command="home"))):
                put(cell, key, msg)

        with FoxgloveClient(url) as viewer:
            wait_while_putting(viewer, put_each, lambda s: rgb_topic in s.messages and "/log" in s.messages)
            before = len(viewer.state.messages[rgb_topic])
            camera = Camera(cell, rate_hz=30.0, frames=45, size=(64, 48)).start()
            camera.join()
            # The view handles samples in arrival order: once a later command's line is shown, so are the frames.
            put(cell, KEYS.arm_command("panda"), ArmCommand(header=Header(), command="stop"))
            viewer.wait_for(lambda s: any(r.message.message == "command stop" for r in s.messages["/log"]))
            shown = len(viewer.state.messages[rgb_topic]) - before
            topics = set(viewer.state.channels)
        assert topics == {rgb_topic, "/oracle/camera/overhead/rgbd/calibration", "/tf", "/log"}
        span_s = camera.put_times[-1] - camera.put_times[0]
        assert 0.5 * 5 * span_s <= shown <= 5 * span_s + 2  # 5 Hz of a 30 Hz camera
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err


def test_a_port_in_use_is_one_line_and_exit_2(bus, capsys):
    _, session, endpoint = bus
    with View(session, config=ViewConfig(port=0), keys=KEYS) as view:
        port = view.port
        rc = view_main(["--port", str(port), "--connect", endpoint, "-q", "--duration", "5"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err == f"oracle-grasp view: port {port} is in use on 127.0.0.1 (another view?): choose another --port\n"


def put_until(put_once, condition, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError("the view never showed what was put")
        put_once()
        time.sleep(0.02)  # the next put, not a wait for anything: the condition is what is awaited


@pytest.mark.parametrize("flags, says", [
    (["--max-image-rate", "-1"], "--max-image-rate -1.0: expected >= 0 Hz (0 = every frame)"),
    (["--port", "70000"], "--port 70000: expected 0..65535 (0 = any free port)"),
    (["--keys", "oracle/**/camera**"], "key 'oracle/**/camera**' is not a Zenoh key expression"),
    (["--backlog", "0"], "--backlog 0: expected >= 1 message"),
])
def test_bad_flags_are_one_line_and_exit_2_before_joining_the_bus(flags, says, capsys):
    assert view_main([*flags, "--mode", "client", "--connect", "tcp/127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("oracle-grasp view: ") and says in err and err.count("\n") == 1


def wait_until(condition, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError("condition not met in time")
        time.sleep(0.01)  # polling a counter the server updates; no event to wait on


@pytest.mark.slow
def test_a_running_cell_shows_in_foxglove(tmp_path):
    """The real agents (router, arm, camera, reasoner as processes), one pick, seen through the view."""
    from shared.clients.client import WorkcellClient
    from shared.clients.demo import WorkcellOptions, workcell_specs
    from shared.clients.launcher import ProcessGroup
    from shared.session import AgentRuntime

    opts = WorkcellOptions(realtime=0, log_dir=tmp_path / "logs")
    # Not the 60-100 Hz joints and transforms: a Python viewer on a loaded machine would lag behind them, and the
    # server would drop its oldest messages, events included (the fast tests check those topics).
    wanted = {"/oracle/camera/overhead/rgbd/rgb", "/oracle/grasp/overhead/annotations", "/oracle/grasp/overhead/pose",
              "/oracle/viz/overhead/grasp", "/oracle/arm/panda/trajectory/plan", "/oracle/arm/panda/trajectory/path",
              "/scene", "/log"}
    with ProcessGroup(specs=workcell_specs(opts), log_dir=opts.log_dir) as group, \
            AgentRuntime(role="viewer", settings=group.settings, handle_signals=False) as rt, \
            View(rt.session, config=ViewConfig(port=0, scene=True), keys=rt.keys) as view:
        # Connect once the streams' topics exist, as a person opening Foxglove on a running cell would.
        wait_until(lambda: view.stats.converted.exported["/oracle/camera/overhead/rgbd/rgb"] > 0, timeout_s=60)
        with FoxgloveClient(f"ws://127.0.0.1:{view.port}", topics=wanted) as viewer:
            result, grasp = WorkcellClient(rt).pick()
            seen = viewer.wait_for(lambda s: wanted <= set(s.messages) and any(
                item.message.message.startswith("pick ") for item in s.messages["/log"]), timeout_s=60)
    assert grasp is not None and grasp.status == "ok"
    rgb = seen.messages["/oracle/camera/overhead/rgbd/rgb"][-1].message
    assert (rgb.width, rgb.height, rgb.encoding) == (640, 480, "rgb8")
    annotations = seen.messages["/oracle/grasp/overhead/annotations"][-1].message
    assert (annotations.circles[1].position.x, annotations.circles[1].position.y) == pytest.approx(grasp.refined_pixel)
    lines = [item.message.message for item in seen.messages["/log"]]
    assert any(line.startswith(f"pick {result.status}") for line in lines)
    assert len(seen.messages["/oracle/arm/panda/trajectory/path"][-1].message.entities[0].lines[0].points) > 10

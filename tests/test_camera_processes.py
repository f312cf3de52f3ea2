"""Camera and world owner in separate processes on a real bus: the frames show
the world the other process moves (a box it lifts comes closer in depth), each
frame stamped with the sim time of the state it shows."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np

from arm_agent.truth import annotated_grasp
from arm_agent.world import annotation_to_world
from camera_agent import fake_world
from camera_agent.render import load_model
from shared import codec
from shared.images import decode_depth_m
from shared.keys import Keys
from shared.messages import ArmCommand, Grasp, GraspRequest, Header, PickResult, Pose, RgbdFrame, SimModel, SimState
from tests.helpers.inbox import Inbox
from tests.helpers.processes import REPO, agent_env, stop_process

WORLD = "proc"
SPEED, LIFT = 0.05, 0.12  # m/s, m: the box rises for 2.4 s of sim time


def _spawn(args: list[str], endpoint: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", *args, "--mode", "client", "--connect", endpoint],
                            cwd=REPO, env=agent_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _box_top_depth_seen(frame: RgbdFrame) -> tuple[float, float]:
    """(depth measured at the box's centre pixel, depth expected at the frame's sim time)."""
    t_s = frame.header.stamp_ns / 1e9
    top_z = fake_world.box_bottom_z(t_s, speed_m_s=SPEED, lift_m=LIFT) + 2 * fake_world.BOX_HALF
    z = frame.T_world_camera.p[2] - top_z
    intr = frame.intrinsics
    u = intr.cx + intr.fx * (fake_world.BOX_X - frame.T_world_camera.p[0]) / z
    v = intr.cy - intr.fy * (fake_world.BOX_Y - frame.T_world_camera.p[1]) / z
    return float(decode_depth_m(frame.depth)[round(v), round(u)]), z


def test_frames_follow_the_world_of_another_process(zenoh_router, client_session):
    keys = Keys()
    alive = Inbox(client_session, keys.alive("camera", "overhead"), liveliness=True)
    frames = Inbox(client_session, keys.camera_rgbd("overhead"), RgbdFrame)
    camera = _spawn(["camera_agent", "--source", "mujoco", "--world", WORLD, "--camera", "overhead",
                     "--rate", "10"], zenoh_router.endpoint)
    world = None
    try:
        alive.get(timeout_s=30)  # the camera is on the bus before the box starts to rise
        world = _spawn(["camera_agent.fake_world", "--world", WORLD, "--rate", "30", "--speed", str(SPEED),
                        "--lift", str(LIFT)], zenoh_router.endpoint)
        seen = []
        while not seen or seen[-1][0] < LIFT / SPEED + 0.2:
            _, frame, _ = frames.get(timeout_s=30)
            seen.append((frame.header.stamp_ns / 1e9, *_box_top_depth_seen(frame)))
    finally:
        frames.close()
        alive.close()
        errors = [stop_process(p, timeout_s=10) for p in (camera, world) if p is not None]
    stamps, measured, expected = map(np.array, zip(*seen))
    assert np.all(np.diff(stamps) >= 0), "frames went back in sim time"
    np.testing.assert_allclose(measured, expected, atol=0.002, err_msg="\n".join(errors))
    assert measured[0] - measured[-1] > LIFT / 2, "the box did not come closer: the frames did not follow the world"
    assert len(set(np.round(measured, 3))) >= 3  # several heights seen on the way up



# --------------------------------------------------------------------------- with the arm agent

ARM_WORLD = "armcell"
RAY_SAMPLES = 15  # per image side


def _ray_depths(model, data, frame: RgbdFrame, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(z-depth, body id hit) of (u, v) pixels, ray-cast in the world at the frame's state (0, -1: nothing)."""
    intr, cam = frame.intrinsics, model.camera(frame.camera).id
    rot = data.cam_xmat[cam].reshape(3, 3)
    visible = np.array([1, 1, 1, 0, 0, 0], np.uint8)  # the renderer's default geom groups
    geom = np.array([-1], np.int32)
    depths, bodies = [], []
    for u, v in pixels:
        d_world = rot @ np.array([(u - intr.cx) / intr.fx, -(v - intr.cy) / intr.fy, -1.0])  # z-depth 1
        norm = np.linalg.norm(d_world)
        dist = mujoco.mj_ray(model, data, data.cam_xpos[cam], d_world / norm, visible, 1, -1, geom)
        depths.append(dist / norm if dist >= 0 else 0.0)
        bodies.append(int(model.geom_bodyid[geom[0]]) if dist >= 0 else -1)
    return np.array(depths), np.array(bodies)


def _pixel_grid(frame: RgbdFrame, centre: tuple[float, float] | None, n: int = RAY_SAMPLES) -> np.ndarray:
    """n x n pixels over the image, or over 60 px around ``centre``, inside the image."""
    w, h = frame.rgb.width, frame.rgb.height
    if centre is None:
        us, vs = np.linspace(5, w - 6, n), np.linspace(5, h - 6, n)
    else:
        us, vs = centre[0] + np.linspace(-30, 30, n), centre[1] + np.linspace(-30, 30, n)
    grid = np.array([(round(u), round(v)) for v in vs for u in us])
    return grid[(grid[:, 0] >= 0) & (grid[:, 0] < w) & (grid[:, 1] >= 0) & (grid[:, 1] < h)]


def _top_z(frame: RgbdFrame, pixels: np.ndarray, depths: np.ndarray) -> float:
    """The highest world z among deprojected pixels (the frame's intrinsics and pose only)."""
    intr, pose = frame.intrinsics, frame.T_world_camera
    r = _rotation(pose.q_wxyz)
    p_cam = np.stack([(pixels[:, 0] - intr.cx) / intr.fx * depths, -(pixels[:, 1] - intr.cy) / intr.fy * depths,
                      -depths])
    return float((r @ p_cam)[2].max() + pose.p[2])


def _rotation(q_wxyz) -> np.ndarray:
    w, x, y, z = q_wxyz
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _object_pixel(data, frame: RgbdFrame, body: int) -> tuple[float, float]:
    """Where the body's origin projects in the frame."""
    intr, pose = frame.intrinsics, frame.T_world_camera
    p = _rotation(pose.q_wxyz).T @ (data.xpos[body] - np.asarray(pose.p))
    return intr.cx + intr.fx * p[0] / -p[2], intr.cy - intr.fy * p[1] / -p[2]


class ArmCell:
    """What the test knows of the arm agent's world, from the bus alone: the
    model, the SimStates by stamp, and the ground-truth grasp of a request."""

    def __init__(self, session) -> None:
        self.session, self.keys = session, Keys()
        self.states = Inbox(session, self.keys.sim_state(ARM_WORLD), SimState)
        self.states.get(timeout_s=60)  # the arm agent is up and its world exists
        reply = list(session.get(self.keys.sim_model(ARM_WORLD), timeout=10.0))[0]
        self.info = codec.decode(reply.ok.payload.to_bytes(), SimModel)
        self.model = load_model(self.info.mjcf, assets=self.info.assets)
        self.data = mujoco.MjData(self.model)
        self.body = self.model.body(self.info.object_body).id
        self._qpos_by_stamp: dict[int, np.ndarray] = {}

    def set_state(self, stamp_ns: int) -> bool:
        """Put the world in the state stamped ``stamp_ns`` (False if that state was not seen)."""
        while True:
            try:
                _, state, _ = self.states.get(timeout_s=0.0)
            except TimeoutError:
                break
            self._qpos_by_stamp[state.header.stamp_ns] = state.qpos
        qpos = self._qpos_by_stamp.get(stamp_ns)
        if qpos is None:
            return False
        self.data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self.data)
        return True

    def object_z(self) -> float:
        return float(self.data.xpos[self.body][2])

    def truth_grasp(self, request: GraspRequest) -> Grasp:
        _, state, _ = self.states.wait_for(lambda _k, s, _kind: s.header.stamp_ns >= request.not_before_ns, 30)
        self._qpos_by_stamp[state.header.stamp_ns] = state.qpos
        self.set_state(state.header.stamp_ns)
        pose = Pose(p=tuple(self.data.xpos[self.body]), q_wxyz=tuple(self.data.xquat[self.body]))
        ann = annotation_to_world(self.info.annotations[0], pose)
        return annotated_grasp(self.model, self.data, center_world=np.array(ann.center),
                               axis_world=np.array(ann.axis), camera="overhead", request_id=request.request_id,
                               stamp_ns=state.header.stamp_ns)

    def check_frame(self, frame: RgbdFrame) -> tuple[float, float] | None:
        """Compare the frame's depth with rays cast at its state; (lift, seen top z of the box) if visible."""
        if not self.set_state(frame.header.stamp_ns):
            return None
        pixels = np.vstack([_pixel_grid(frame, None),
                            _pixel_grid(frame, _object_pixel(self.data, frame, self.body))])
        want, hit = _ray_depths(self.model, self.data, frame, pixels)
        got = decode_depth_m(frame.depth)[pixels[:, 1], pixels[:, 0]]
        close = np.abs(got - want) < 0.002
        assert close.mean() > 0.95, f"frame {frame.header.seq}: {np.round(got[~close] - want[~close], 3)}"
        on_box = (hit == self.body) & close  # not the few edge pixels where a finger and the box meet
        if not on_box.any():
            return np.nan, np.nan
        return self.object_z(), _top_z(frame, pixels[on_box], got[on_box])

    def close(self) -> None:
        self.states.close()


def _put(session, key: str, msg) -> None:
    session.put(key, codec.encode(msg), encoding=codec.zenoh_encoding(msg))


def test_frames_show_the_object_the_arm_agent_lifts(zenoh_router, client_session):
    """The real arm agent picks a box (the test answers its request with the
    ground-truth grasp); every frame from the camera process matches rays cast
    through the world at that frame's SimState, and the box seen in the frames
    rises with it."""
    keys = Keys()
    inboxes = [Inbox(client_session, key, cls) for key, cls in (
        (keys.camera_rgbd("overhead"), RgbdFrame), (keys.request("overhead"), GraspRequest),
        (keys.arm_result("panda"), PickResult))]
    frames, requests, results = inboxes
    alive = Inbox(client_session, keys.alive("camera", "overhead"), liveliness=True)
    procs = [_spawn(["arm_agent", "--world", ARM_WORLD, "--object", "cardboard box", "--seed", "3",
                     "--grasp-timeout-s", "30", "--unsigned"], zenoh_router.endpoint),
             _spawn(["camera_agent", "--world", ARM_WORLD, "--camera", "overhead", "--rate", "10",
                     "--size", "320x240"], zenoh_router.endpoint)]
    cell, seen, result = None, [], None
    try:
        alive.get(timeout_s=60)
        cell = ArmCell(client_session)
        _put(client_session, keys.arm_command("panda"),
             ArmCommand(header=Header.now(), command="pick", request_id="lift-1", camera="overhead"))
        _, request, _ = requests.get(timeout_s=60)
        _put(client_session, keys.grasp("overhead"), cell.truth_grasp(request))
        rest_z = cell.object_z()  # at the request the box lies on the table
        while result is None:
            _, frame, _ = frames.get(timeout_s=30)
            checked = cell.check_frame(frame)
            if checked is not None:
                seen.append(checked)
            result = _poll(results)
    finally:
        for inbox in (*inboxes, alive, *([cell] if cell else [])):
            inbox.close()
        errors = [stop_process(p, timeout_s=10) for p in procs]
    assert result.success, f"{result.reason}\n" + "\n".join(e[-2000:] for e in errors)
    assert len(seen) >= 10
    heights = [(z - rest_z, top) for z, top in seen if not np.isnan(top)]
    rest = [top for lift, top in heights if lift < 0.005]
    up = [top for lift, top in heights if lift > 0.05]
    assert rest and up, f"the box was not seen both on the table and lifted: {heights}"
    assert min(up) > max(rest) + 0.04, "the lifted box does not appear higher in depth"
    # Seen from above, the box's top rises with it: top - lift stays where the top was at rest.
    assert all(abs(top - lift - max(rest)) < 0.01 for lift, top in heights), heights


def _poll(inbox: Inbox):
    try:
        return inbox.get(timeout_s=0.0)[1]
    except TimeoutError:
        return None

"""Camera benchmark: render rate, image encodings, and frames over Zenoh next to raw puts.

    .venv/bin/python bench/bench_camera.py [--seconds 8] [--skip-transport]

Prints, each figure beside its baseline or target:

1. render rate at 640x480 RGB-D of the arm agent's cell (if importable) and
   of the fake world (shadows off, the default, and on), target >= 10 Hz;
2. the encodings at 640x480 of a rendered frame, clean and with a real
   sensor's noise: bytes per frame, MB/s at 30 Hz, encode and decode CPU
   time per image and as a share of one core at 30 Hz;
3. camera -> subscriber on loopback (peer to peer, two processes): one-way
   latency (median, p90), sustained rate and frames lost of the real camera
   agent following a moving fake world at --rate 30, next to a raw Zenoh put
   of the same number of bytes at the same rate (targets: median <= 5 ms,
   >= 30 Hz, <= 1.3x the raw put); then throughput: the camera agent
   republishing one frame (files source, --loop --rate 1000) next to raw
   puts offered at 1000 Hz;
4. camera RSS with a subscriber that never reads (it must stay flat).

Figures measured on the 2-core development machine (shared with other jobs,
so noisy) are in the report of the run that wrote this file and in README.
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import zenoh  # noqa: E402

from camera_agent import fake_world  # noqa: E402
from camera_agent.render import RenderConfig, SceneRenderer, load_model  # noqa: E402
from shared import codec  # noqa: E402
from shared.clients.launcher import free_port  # noqa: E402
from shared.images import decode_depth_m, decode_rgb, encode_depth, encode_rgb  # noqa: E402
from shared.keys import Keys  # noqa: E402
from shared.messages import RgbdFrame  # noqa: E402
from shared.session import ZenohSettings, open_session  # noqa: E402

W, H = 640, 480
RAW_KEY = "bench/raw"


# --------------------------------------------------------------------------- 1. render


def scenes() -> list[tuple[str, object, object]]:
    """(name, compiled model, qpos at a few states): the arm agent's cell when importable, and the fake world."""
    out = []
    try:
        from arm_agent.workcell import Workcell, WorkcellConfig

        workcell = Workcell(WorkcellConfig(seed=0))
        info = workcell.sim_model("cell")
        qpos = np.asarray(workcell.sim_state("cell").qpos)
        out.append(("arm cell (Franka, table, object)", load_model(info.mjcf, assets=info.assets), [qpos] * 3))
    except Exception as exc:  # noqa: BLE001 - the bench still runs without the arm agent
        print(f"   (arm agent scene unavailable: {exc})")
    states = [fake_world.box_qpos(i * 0.05, speed_m_s=0.1, lift_m=0.2) for i in range(3)]
    out.append(("fake world (table, box)", load_model(fake_world.SCENE_XML), states))
    return out


def render_views(model, states, n: int, *, shadows: bool) -> tuple[float, object]:
    """Median ms of a full RGB-D render (state set + two passes) and the last view."""
    times = []
    with SceneRenderer(model, RenderConfig(camera="overhead", width=W, height=H, shadows=shadows)) as renderer:
        for i in range(n + 2):
            renderer.set_state(states[i % len(states)])
            start = time.perf_counter()
            view = renderer.render()
            times.append(time.perf_counter() - start)
    return float(np.median(times[2:])) * 1e3, view


def with_sensor_noise(rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A real sensor's noise (sigma 2 grey levels, 1 mm of depth): it is what makes real frames compress worse."""
    rng = np.random.default_rng(0)
    noisy_rgb = np.clip(rgb + rng.normal(0, 2, rgb.shape), 0, 255).astype(np.uint8)
    noisy_depth = np.where(depth > 0, depth + rng.normal(0, 0.001, depth.shape), 0).astype(np.float32)
    return noisy_rgb, noisy_depth


# --------------------------------------------------------------------------- 2. encodings


def _time_ms(fn, reps: int) -> tuple[float, object]:
    out, times = None, []
    for _ in range(reps):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1e3, out


def encoding_rows(rgb: np.ndarray, depth: np.ndarray, reps: int) -> list[tuple[str, int, float, float, float]]:
    """(name, bytes, MB/s at 30 Hz, encode ms, decode ms) per encoding."""
    cases = [("rgb8", lambda: encode_rgb(rgb, "rgb8"), decode_rgb),
             ("png (level 1)", lambda: encode_rgb(rgb, "png", png_level=1), decode_rgb),
             ("png (level 6)", lambda: encode_rgb(rgb, "png", png_level=6), decode_rgb),
             ("jpeg q90", lambda: encode_rgb(rgb, "jpeg", jpeg_quality=90), decode_rgb),
             ("jpeg q75", lambda: encode_rgb(rgb, "jpeg", jpeg_quality=75), decode_rgb),
             ("depth_f32_m", lambda: encode_depth(depth, "depth_f32_m"), decode_depth_m),
             ("depth_u16_mm", lambda: encode_depth(depth, "depth_u16_mm"), decode_depth_m),
             ("png_depth_u16_mm (level 1)", lambda: encode_depth(depth, "png_depth_u16_mm", png_level=1), decode_depth_m),
             ("png_depth_u16_mm (level 6)", lambda: encode_depth(depth, "png_depth_u16_mm", png_level=6), decode_depth_m)]
    rows = []
    for name, enc, dec in cases:
        enc_ms, image = _time_ms(enc, reps)
        dec_ms, _ = _time_ms(lambda: dec(image), reps)
        rows.append((name, len(image.data), len(image.data) * 30 / 1e6, enc_ms, dec_ms))
    return rows


# --------------------------------------------------------------------------- 3. transport


def spawn(args: list[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, *args], cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class Receiver:
    """Counts samples, frames lost (gaps in the sender's sequence) and one-way
    latencies (receive wall time minus the sender's stamp)."""

    def __init__(self, stamp_of) -> None:
        self._stamp_of = stamp_of  # payload -> (sent wall ns, sequence number)
        self._lock = threading.Lock()
        self.latencies_ms: list[float] = []
        self.arrival_ms: list[float] = []  # before decoding
        self.seqs: list[int] = []
        self.first = self.last = None
        self.recording = False
        self.started = threading.Event()

    def __call__(self, sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        arrived = time.time_ns()
        sent_ns, seq = self._stamp_of(payload)  # decodes a frame, like a real subscriber does
        now = time.time_ns()
        self.started.set()
        if not self.recording:
            return
        with self._lock:
            self.latencies_ms.append((now - sent_ns) / 1e6)
            self.arrival_ms.append((arrived - sent_ns) / 1e6)
            self.seqs.append(seq)
            self.first = self.first or time.monotonic()
            self.last = time.monotonic()

    def summary(self) -> tuple[float, float, float, int, int, float]:
        """(median ms, p90 ms, rate Hz, samples, lost, median ms before decoding)."""
        with self._lock:
            lat = np.array(self.latencies_ms)
            n = len(lat)
            rate = (n - 1) / (self.last - self.first) if n > 1 else 0.0
            arrival = float(np.median(self.arrival_ms))
            lost = int(np.clip(np.diff(self.seqs) - 1, 0, None).sum()) if n > 1 else 0
        return float(np.median(lat)), float(np.percentile(lat, 90)), rate, n, lost, arrival


def frame_stamp(payload: bytes) -> tuple[int, int]:
    header = codec.decode(payload, RgbdFrame).header
    return header.wall_ns, header.seq


def raw_stamp(payload: bytes) -> tuple[int, int]:
    return struct.unpack_from("<qq", payload)


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def measure(session: zenoh.Session, key: str, receiver: Receiver, seconds: float) -> tuple:
    sub = session.declare_subscriber(key, receiver)
    try:
        if not receiver.started.wait(60):
            raise RuntimeError(f"no samples on {key} within 60 s: is the publisher running?")
        receiver.recording = True
        time.sleep(seconds)  # measuring for a duration, not synchronising
        receiver.recording = False
    finally:
        sub.undeclare()
    return receiver.summary()


def camera_runs(seconds: float, files_dir: Path) -> tuple[tuple, tuple, int, tuple]:
    """The camera agent: paced at 30 Hz from a moving fake world, then one frame republished at 1000 Hz.

    Returns (paced figures, unpaced figures, bytes per frame, RSS with a stalled subscriber).
    """
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    camera = spawn(["-m", "camera_agent", "--source", "mujoco", "--world", "bench", "--camera", "overhead",
                    "--rate", "30", "--listen", endpoint])
    world = spawn(["-m", "camera_agent.fake_world", "--world", "bench", "--rate", "60", "--speed", "0.01",
                   "--lift", "0.5", "--connect", endpoint])
    frame_key = Keys().camera_rgbd("overhead")
    session = open_session(ZenohSettings(mode="peer", connect=(endpoint,)))
    try:
        paced = measure(session, frame_key, Receiver(frame_stamp), seconds)
        frame_bytes = _one_frame_size(session, frame_key)
        rss = stalled_subscriber_rss(endpoint, camera.pid, frame_key, seconds)
    finally:
        session.close()
        stop(world)
        stop(camera)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    files = spawn(["-m", "camera_agent", "--source", "files", str(files_dir), "--loop", "--rate", "1000",
                   "--camera", "overhead", "--listen", endpoint])
    session = open_session(ZenohSettings(mode="peer", connect=(endpoint,)))
    try:
        unpaced = measure(session, frame_key, Receiver(frame_stamp), seconds)
    finally:
        session.close()
        stop(files)
    return paced, unpaced, frame_bytes, rss


def raw_run(frame_bytes: int, rate_hz: float, seconds: float) -> tuple:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    raw_proc = spawn([__file__, "--raw-publisher", endpoint, str(frame_bytes), str(rate_hz)])
    session = open_session(ZenohSettings(mode="peer", connect=(endpoint,)))
    try:
        return measure(session, RAW_KEY, Receiver(raw_stamp), seconds)
    finally:
        session.close()
        stop(raw_proc)


def write_frame_files(folder: Path, view) -> Path:
    """One rendered view in the files source's convention: NAME.png, NAME_depth.npy, intrinsics.json."""
    import json

    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "frame.png"), cv2.cvtColor(view.rgb, cv2.COLOR_RGB2BGR))
    np.save(folder / "frame_depth.npy", view.depth_m)
    intr = view.intrinsics
    (folder / "intrinsics.json").write_text(json.dumps({"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy}))
    return folder


def transport(seconds: float, view) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        paced, unpaced, frame_bytes, rss = camera_runs(seconds, write_frame_files(Path(tmp), view))
    raw_paced = raw_run(frame_bytes, 30.0, seconds)
    raw_unpaced = raw_run(frame_bytes, 1000.0, seconds)
    print(f"\n3. frames over Zenoh, loopback, peer to peer, {frame_bytes / 1e6:.2f} MB per frame, "
          f"{seconds:.0f} s each")
    print(f"   {'':44} {'median ms':>10} {'p90 ms':>8} {'rate Hz':>8} {'frames':>7} {'lost':>5} "
          f"{'undecoded ms':>13}")
    for name, row in (("camera agent at --rate 30 -> subscriber", paced), ("raw put of the same bytes at 30 Hz", raw_paced),
                      ("camera agent republishing at --rate 1000", unpaced),
                      ("raw put of the same bytes offered at 1000 Hz", raw_unpaced)):
        print(f"   {name:44} {row[0]:10.2f} {row[1]:8.2f} {row[2]:8.1f} {row[3]:7d} {row[4]:5d} {row[5]:13.2f}")
    print("   (latency: sender's stamp to the decoded frame; 'undecoded': to the bytes, before msgpack decoding;")
    print("    lost: gaps in the sender's sequence; at 1000 Hz offered the link saturates and the rate is the throughput)")
    print(f"   latency ratio camera / raw at 30 Hz: {paced[0] / raw_paced[0]:.2f}x "
          f"(target <= 1.3x; median <= 5 ms; >= 30 Hz)")
    print(f"   throughput camera / raw: {unpaced[2]:.0f} / {raw_unpaced[2]:.0f} frames/s")
    print(f"\n4. camera RSS with a subscriber that never reads: {rss[0]:.0f} MB -> {rss[1]:.0f} MB "
          f"over {seconds:.0f} s (max {rss[2]:.0f} MB); frames still delivered to a reader: {rss[3]}")


def _one_frame_size(session: zenoh.Session, key: str) -> int:
    sizes: list[int] = []
    got = threading.Event()
    sub = session.declare_subscriber(key, lambda s: (sizes.append(len(s.payload.to_bytes())), got.set()))
    try:
        got.wait(30)
    finally:
        sub.undeclare()
    return sizes[0]


def stalled_subscriber_rss(endpoint: str, pid: int, key: str, seconds: float) -> tuple[float, float, float, int]:
    """Camera RSS (start, end, max) while one session subscribes and never reads; frames a reader still got."""
    stalled = open_session(ZenohSettings(mode="peer", connect=(endpoint,)))
    reader = open_session(ZenohSettings(mode="peer", connect=(endpoint,)))
    never_read = stalled.declare_subscriber(key)  # a FIFO channel nobody drains
    counted = [0]
    live = reader.declare_subscriber(key, lambda _s: counted.__setitem__(0, counted[0] + 1))
    try:
        start = rss_mb(pid)
        samples = [start]
        for _ in range(int(seconds)):
            time.sleep(1.0)  # sampling RSS once a second
            samples.append(rss_mb(pid))
    finally:
        live.undeclare()
        never_read.undeclare()
        reader.close()
        stalled.close()
    return start, samples[-1], max(samples), counted[0]


def raw_publisher(endpoint: str, size: int, rate_hz: float) -> None:
    """Puts ``size`` bytes at ``rate_hz``, the send time and a sequence number in the first 16 bytes."""
    session = open_session(ZenohSettings(mode="peer", listen=(endpoint,)))
    pub = session.declare_publisher(RAW_KEY, congestion_control=zenoh.CongestionControl.DROP, express=True)
    payload = bytearray(size)
    try:
        period, next_t, seq = 1.0 / rate_hz, time.monotonic(), 0
        while True:
            seq += 1
            struct.pack_into("<qq", payload, 0, time.time_ns(), seq)
            pub.put(bytes(payload))
            next_t = max(next_t + period, time.monotonic())
            time.sleep(max(0.0, next_t - time.monotonic()))
    except KeyboardInterrupt:
        pass
    finally:
        pub.undeclare()
        session.close()


# --------------------------------------------------------------------------- main


def main() -> int:
    if len(sys.argv) == 5 and sys.argv[1] == "--raw-publisher":
        import signal

        signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
        raw_publisher(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="duration of each transport run")
    parser.add_argument("--renders", type=int, default=30, help="renders per scene for the median")
    parser.add_argument("--reps", type=int, default=15, help="repetitions per encoding for the median")
    parser.add_argument("--skip-transport", action="store_true")
    args = parser.parse_args()
    print(f"1. render {W}x{H} RGB-D from the overhead camera (CPU, EGL), median of {args.renders}:")
    views = []
    for name, model, states in scenes():
        off_ms, view = render_views(model, states, args.renders, shadows=False)
        on_ms, _ = render_views(model, states, max(5, args.renders // 4), shadows=True)
        views.append((name, view))
        print(f"   {name:34} shadows off (default) {off_ms:6.1f} ms = {1e3 / off_ms:5.1f} Hz;"
              f"  shadows on {on_ms:6.1f} ms = {1e3 / on_ms:5.1f} Hz   (target >= 10 Hz)")
    name, view = views[0]
    for label, (rgb, depth) in ((f"{name}, clean render", (view.rgb, view.depth_m)),
                                (f"{name}, with sensor noise", with_sensor_noise(view.rgb, view.depth_m))):
        print(f"\n2. encodings at {W}x{H}, per image: {label}")
        print(f"   {'encoding':28} {'bytes':>9} {'MB/s @30Hz':>11} {'encode ms':>10} {'decode ms':>10} "
              f"{'core @30Hz: encode':>19} {'decode':>7}")
        for row_name, nbytes, mbs, enc_ms, dec_ms in encoding_rows(rgb, depth, reps=args.reps):
            # ms per image x 30 images per second = ms of CPU per second; / 10 = percent of one core
            print(f"   {row_name:28} {nbytes:9d} {mbs:11.1f} {enc_ms:10.2f} {dec_ms:10.2f} "
                  f"{enc_ms * 3:18.1f}% {dec_ms * 3:6.1f}%")
    if not args.skip_transport:
        transport(args.seconds, view)
    return 0


if __name__ == "__main__":
    sys.exit(main())

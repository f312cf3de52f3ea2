"""Recorder benchmark: nothing lost at camera + arm rates, and what it costs.

    .venv/bin/python bench/bench_record.py [--duration 10] [--compression none lz4 zstd]

For each compression, a publisher process puts 640x480 RGB-D frames (rgb8 +
depth_f32_m, ~2.1 MB each, rendered from the fake world so that they
compress like real ones) at 30 Hz and ArmStates at 100 Hz for --duration
seconds (60 for the full figure), peer to peer on loopback, reliable and
blocking (so every put reaches the recorder: what is measured is the
recorder, not the transport). The real `oracle-grasp record` process records
them. Printed side by side, `none` being the baseline:

    published vs recorded (frames, states), recorder CPU % of one core over
    the run, MB written, MB/s to disk, compression ratio, peak queue (MB)
    and how long the recorder needed after the last put to drain it.

After the publisher exits the recorder gets one second of grace (data still
in the sockets) before SIGINT; it then writes what it holds and finishes.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("MUJOCO_GL", "egl")

from mcap.reader import make_reader  # noqa: E402

FRAME_KEY = "oracle/camera/overhead/rgbd"
STATE_KEY = "oracle/arm/panda/state"
FRAME_HZ, STATE_HZ = 30.0, 100.0
W, H = 640, 480
CLK_TCK = os.sysconf("SC_CLK_TCK")


# --------------------------------------------------------------------------- publisher process


def rendered_frames(count: int, *, noisy: bool) -> list:
    """``count`` frames of the fake world with its box moving. ``noisy`` adds a
    real sensor's noise (σ = 2 grey levels, 1 mm of depth), which is what
    makes real frames compress far worse than clean renders."""
    import numpy as np

    from camera_agent import fake_world
    from camera_agent.render import RenderConfig, SceneRenderer, load_model
    from shared.messages import Header, Image, RgbdFrame

    model = load_model(fake_world.SCENE_XML, width=W, height=H)
    frames = []
    with SceneRenderer(model, RenderConfig(camera="overhead", width=W, height=H)) as renderer:
        for i in range(count):
            renderer.set_state(fake_world.box_qpos(i / FRAME_HZ, speed_m_s=0.1, lift_m=0.2))
            view = renderer.render()
            rgb, depth = view.rgb, view.depth_m.astype("<f4")
            if noisy:
                rng = np.random.default_rng(i)
                rgb = np.clip(rgb + rng.normal(0, 2, rgb.shape), 0, 255).astype(np.uint8)
                depth = (depth + rng.normal(0, 0.001, depth.shape)).astype("<f4")
            frames.append(RgbdFrame(
                header=Header(), camera="overhead", intrinsics=view.intrinsics, T_world_camera=view.T_world_camera,
                rgb=Image(encoding="rgb8", width=W, height=H, data=rgb.tobytes()),
                depth=Image(encoding="depth_f32_m", width=W, height=H, data=depth.tobytes())))
    return frames


def publish(endpoint: str, duration_s: float, *, noisy: bool) -> dict:
    """Put frames and states at their rates for ``duration_s``; returns the counts put."""
    import zenoh

    from shared import codec
    from shared.messages import ArmState, Header, replace
    from shared.session import ZenohSettings, open_session

    frames = rendered_frames(30, noisy=noisy)
    session = open_session(ZenohSettings(mode="peer", connect=(endpoint,)))
    pubs = {key: session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                           reliability=zenoh.Reliability.RELIABLE) for key in (FRAME_KEY, STATE_KEY)}
    for pub in pubs.values():
        matched = threading.Event()
        listener = pub.declare_matching_listener(lambda s, e=matched: s.matching and e.set())
        if not pub.matching_status:
            matched.wait(30)
        listener.undeclare()
    counts = {"frames": 0, "states": 0}
    print("publishing", flush=True)
    start = time.monotonic()
    while (now := time.monotonic()) - start < duration_s:
        due_frames = int((now - start) * FRAME_HZ) + 1
        due_states = int((now - start) * STATE_HZ) + 1
        while counts["frames"] < due_frames:
            n = counts["frames"]
            msg = replace(frames[n % len(frames)], header=Header.now(seq=n))
            pubs[FRAME_KEY].put(codec.encode(msg), encoding=codec.zenoh_encoding(msg))
            counts["frames"] += 1
        while counts["states"] < due_states:
            n = counts["states"]
            msg = ArmState(header=Header.now(seq=n), arm="panda", q=(0.01 * n,) * 7, dq=(0.0,) * 7)
            pubs[STATE_KEY].put(codec.encode(msg), encoding=codec.zenoh_encoding(msg))
            counts["states"] += 1
        time.sleep(max(0.0, start + min(due_frames / FRAME_HZ, due_states / STATE_HZ) - time.monotonic()))
    for pub in pubs.values():
        pub.undeclare()
    session.close()
    return counts


# --------------------------------------------------------------------------- one run


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def run_once(compression: str, content: str, duration_s: float, folder: Path) -> dict:
    endpoint, output = free_endpoint(), folder / f"bench_{compression}.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    recorder = subprocess.Popen(
        [sys.executable, "-m", "shared.cli", "record", "-o", str(output), "--compression", compression,
         "--listen", endpoint, "--no-recover"], stderr=subprocess.PIPE, text=True, cwd=REPO, env=env)
    log_lines: list[str] = []
    ready = threading.Event()

    def drain() -> None:
        for line in recorder.stderr:
            log_lines.append(line)
            if "oracle.recorder: recording" in line:
                ready.set()
    threading.Thread(target=drain, daemon=True).start()
    if not ready.wait(30):
        raise RuntimeError("recorder did not start:\n" + "".join(log_lines))
    publisher = subprocess.Popen([sys.executable, __file__, "--publisher", endpoint, "--duration", str(duration_s),
                                  "--content", content],
                                 stdout=subprocess.PIPE, text=True, cwd=REPO, env=env)
    assert publisher.stdout.readline().strip() == "publishing"
    cpu0, t0 = cpu_s(recorder.pid), time.monotonic()
    counts = json.loads(publisher.stdout.readline())
    publisher.wait()
    published_at = time.monotonic()
    time.sleep(1.0)  # grace for data still in the sockets, then stop (see the module docstring)
    cpu1 = cpu_s(recorder.pid)
    recorder.send_signal(signal.SIGINT)
    _, _, rusage = os.wait4(recorder.pid, 0)
    done_at = time.monotonic()
    recorded = recorded_counts(output)
    peak = re.findall(r"peak queue (\d+) messages / ([\d.]+) MB", "".join(log_lines))
    total_cpu = rusage.ru_utime + rusage.ru_stime
    size_mb = output.stat().st_size / 1e6
    return {"compression": compression, "content": content, "frames": (counts["frames"], recorded.get(FRAME_KEY, 0)),
            "states": (counts["states"], recorded.get(STATE_KEY, 0)),
            "cpu_during_pct": 100 * (cpu1 - cpu0) / (published_at + 1.0 - t0),
            "cpu_total_pct": 100 * total_cpu / (done_at - t0), "size_mb": size_mb,
            "mb_per_s": size_mb / (done_at - t0), "drain_s": done_at - published_at - 1.0,
            "peak_queue_mb": float(peak[-1][1]) if peak else float("nan"),
            "raw_mb": (counts["frames"] * 2_150_000 + counts["states"] * 200) / 1e6}


def recorded_counts(path: Path) -> dict[str, int]:
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    counts = summary.statistics.channel_message_counts
    return {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}


def print_table(rows: list[dict]) -> None:
    print(f"\n{'frames':<10}{'compression':<12}{'frames put/rec':>16}{'states put/rec':>16}{'CPU % rec':>11}{'CPU % all':>11}"
          f"{'MB':>9}{'MB/s':>8}{'ratio':>7}{'peak q MB':>11}{'drain s':>9}")
    for r in rows:
        ok = "" if r["frames"][0] == r["frames"][1] and r["states"][0] == r["states"][1] else "  LOST"
        print(f"{r['content']:<10}{r['compression']:<12}{'%d/%d' % r['frames']:>16}{'%d/%d' % r['states']:>16}"
              f"{r['cpu_during_pct']:>11.0f}{r['cpu_total_pct']:>11.0f}{r['size_mb']:>9.0f}{r['mb_per_s']:>8.1f}"
              f"{r['size_mb'] / r['raw_mb']:>7.2f}{r['peak_queue_mb']:>11.0f}{r['drain_s']:>9.1f}{ok}")
    print("\nCPU % rec: recorder process, % of one core while publishing (+1 s grace); CPU % all: over its whole run "
          "including the drain after SIGINT. ratio: file size / raw payload bytes. baseline: none.")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=10.0, help="seconds of publishing per run (60: full figure)")
    parser.add_argument("--compression", nargs="+", default=["none", "lz4", "zstd"], choices=["none", "lz4", "zstd"])
    parser.add_argument("--content", nargs="+", default=["rendered", "noisy"], choices=["rendered", "noisy"],
                        help="clean renders, or renders with a real sensor's noise (default: both)")
    parser.add_argument("--publisher", metavar="ENDPOINT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publisher:
        print(json.dumps(publish(args.publisher, args.duration, noisy=args.content == ["noisy"])), flush=True)
        return 0
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_record_") as folder:
        for content in args.content:
            for compression in args.compression:
                rows.append(run_once(compression, content, args.duration, Path(folder)))
                print(f"{content} {compression}: done", file=sys.stderr)
                (Path(folder) / f"bench_{compression}.mcap").unlink()
    print_table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())

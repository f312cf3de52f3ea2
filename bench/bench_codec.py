"""Codec benchmark: encode and decode of wire messages next to msgpack alone and one copy of the bytes.

    .venv/bin/python bench/bench_codec.py [--reps 300]

For a 640x480 RGB-D frame (raw colour + float depth, 2.15 MB) the floor is
one copy of the payload each way: encoding must build the bytes, decoding
must give the images bytes of their own. Prints the median microseconds of
``codec.encode`` / ``codec.decode`` beside ``msgpack.packb`` / ``unpackb`` of
the same body (no checks) and a ``bytearray`` copy of the payload; then the
same for two small messages sent at high rates (ArmState, SimState).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import msgpack  # noqa: E402
import numpy as np  # noqa: E402

from shared import codec  # noqa: E402
from shared.messages import ArmState, Header, Image, Intrinsics, Pose, RgbdFrame, SimState  # noqa: E402


def frame(width: int = 640, height: int = 480) -> RgbdFrame:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8).tobytes()
    depth = rng.uniform(0.3, 2.0, (height, width)).astype("<f4").tobytes()
    return RgbdFrame(header=Header.now(seq=1), camera="overhead", world="cell",
                     rgb=Image(encoding="rgb8", width=width, height=height, data=rgb),
                     depth=Image(encoding="depth_f32_m", width=width, height=height, data=depth),
                     intrinsics=Intrinsics(fx=514.7, fy=514.7, cx=319.5, cy=239.5),
                     T_world_camera=Pose(p=(0.0, 0.0, 1.2), q_wxyz=(0.0, 1.0, 0.0, 0.0)))


def median_us(fn, reps: int) -> float:
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1e6


def row(name: str, msg, reps: int) -> None:
    payload = codec.encode(msg)
    body = msgpack.unpackb(payload, raw=False)
    cls = type(msg)
    enc = median_us(lambda: codec.encode(msg), reps)
    dec = median_us(lambda: codec.decode(payload, cls), reps)
    packb = median_us(lambda: msgpack.packb(body, use_bin_type=True), reps)
    unpackb = median_us(lambda: msgpack.unpackb(payload, raw=False), reps)
    copy = median_us(lambda: bytearray(payload), reps)
    print(f"   {name:24} {len(payload):9d} {enc:9.1f} {packb:9.1f} {dec:9.1f} {unpackb:9.1f} {copy:9.1f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=300, help="repetitions per figure for the median")
    args = parser.parse_args()
    print("median µs per call; msgpack columns: the same body without the codec's checks; copy: bytearray(payload)")
    print(f"   {'message':24} {'bytes':>9} {'encode':>9} {'packb':>9} {'decode':>9} {'unpackb':>9} {'copy':>9}")
    row("RgbdFrame 640x480 raw", frame(), args.reps)
    row("RgbdFrame 320x240 raw", frame(320, 240), args.reps)
    row("ArmState", ArmState(header=Header.now(), arm="panda", q=(0.1,) * 7, dq=(0.0,) * 7,
                             T_world_ee=Pose(p=(0.4, 0.0, 0.5), q_wxyz=(0.0, 1.0, 0.0, 0.0))), args.reps)
    row("SimState (nq 16)", SimState(header=Header.now(), world="cell", model_id="m-1", qpos=np.zeros(16),
                                     qvel=np.zeros(15)), args.reps)
    return 0


if __name__ == "__main__":
    sys.exit(main())

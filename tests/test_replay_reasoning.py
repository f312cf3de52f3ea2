"""Offline re-reasoning: frames and requests recorded from a live cell,
replayed into a fresh reasoner process (deterministic geometric oracle),
give the grasps that were recorded, also once the requests' deadlines have
passed on the wall clock (a replay is always later than the recording)."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np

from shared import codec
from shared.images import encode_depth, encode_rgb
from shared.messages import GraspRequest, Header, Intrinsics, Pose, RgbdFrame, replace
from shared.recording.replay import ReplayConfig, Replayer
from shared.session import open_session
from tests.helpers.processes import reasoner
from tests.helpers.recording import Sample, grasps, publish, record_while, what_was_decided

# What the arm gives a request (its grasp timeout), shortened: the test waits for it to pass.
BUDGET_NS = 4_000_000_000
OVERHEAD = Pose(p=(0.5, 0.0, 1.2), q_wxyz=(0.0, 1.0, 0.0, 0.0))
INTR = Intrinsics(fx=600.0, fy=600.0, cx=320.0, cy=240.0)


def frame(seq: int, centre: tuple[int, int], table_grey: int) -> RgbdFrame:
    """An object (a disc with a bar sticking out) on a table 0.8 m away."""
    rng = np.random.default_rng(seq)
    rgb = np.clip(rng.normal(table_grey, 10, (480, 640, 3)), 0, 255).astype(np.uint8)
    depth = np.full((480, 640), 0.80, np.float32)
    cv2.circle(rgb, centre, 60, (200, 60, 40), -1)
    cv2.circle(depth, centre, 60, 0.70, -1)
    bar = (centre[0] + 60, centre[1] - 8), (centre[0] + 140, centre[1] + 8)
    cv2.rectangle(rgb, *bar, (60, 60, 200), -1)
    cv2.rectangle(depth, *bar, 0.74, -1)
    return RgbdFrame(header=Header.now(seq=seq, stamp_ns=seq * 1_000_000_000), camera="overhead", world="cell",
                     rgb=encode_rgb(rgb, "rgb8"), depth=encode_depth(depth, "depth_f32_m"),
                     intrinsics=INTR, T_world_camera=OVERHEAD)


def cell_traffic() -> list[Sample]:
    samples = []
    # Tables of different shades: the geometric oracle's image cache takes two
    # frames with the same background for one (mean grey difference < 12).
    for seq, centre, grey in ((1, (200, 150), 110), (2, (380, 330), 170)):
        f = frame(seq, centre, grey)
        header = Header.now()
        req = GraspRequest(header=header, request_id=f"r-{seq}", camera="overhead",
                           not_before_ns=f.header.stamp_ns, deadline_wall_ns=header.wall_ns + BUDGET_NS)
        samples += [("oracle/camera/overhead/rgbd", codec.encode(f), codec.zenoh_encoding(f)),
                    ("oracle/request/overhead", codec.encode(req), codec.zenoh_encoding(req))]
    return samples


def deadlines_passed(traffic: list[Sample]) -> None:
    """Return once every request's deadline is behind the wall clock."""
    last = max(codec.decode(p, GraspRequest).deadline_wall_ns for k, p, _ in traffic if k.startswith("oracle/request/"))
    threading.Event().wait(max(0.0, (last - time.time_ns()) / 1e9 + 0.05))  # waiting for the clock, not for a process


def test_replayed_frames_and_requests_give_the_recorded_grasps(zenoh_router, client_settings, tmp_path):
    traffic = cell_traffic()
    live, offline = tmp_path / "live.mcap", tmp_path / "offline.mcap"
    with open_session(client_settings) as recorder_session, open_session(client_settings) as other:
        with reasoner(zenoh_router.endpoint):
            # Frames, requests and the two grasps the reasoner answers with (not the pool's bids and claims,
            # which would count towards the messages waited for).
            record_while(recorder_session, live, len(traffic) + 2, lambda: publish(other, traffic),
                         keys=("oracle/camera/**", "oracle/request/**", "oracle/grasp/**"))
        deadlines_passed(traffic)
        with reasoner(zenoh_router.endpoint):
            record_while(recorder_session, offline, 2, lambda: Replayer(
                other, [live], config=ReplayConfig(keys=("oracle/camera/**", "oracle/request/**"), rate=4.0),
                stop=threading.Event()).run(), keys=("oracle/grasp/**",))
    recorded, replayed = grasps(live), grasps(offline)
    assert [g.request_id for g in recorded] == ["r-1", "r-2"] and all(g.status == "ok" for g in recorded)
    assert recorded[0].pixel != recorded[1].pixel  # two different scenes, two different grasps
    assert [what_was_decided(g) for g in replayed] == [what_was_decided(g) for g in recorded]


def test_a_request_keeps_its_budget_whenever_it_arrives():
    from reasoner_agent.requests import local_deadline_ns

    made = Header(wall_ns=1_000 * 10**9)
    old = GraspRequest(header=made, request_id="r", camera="overhead", deadline_wall_ns=made.wall_ns + BUDGET_NS)
    assert local_deadline_ns(old, received_wall_ns=made.wall_ns + 60 * 10**9) == made.wall_ns + 60 * 10**9 + BUDGET_NS
    assert local_deadline_ns(replace(old, deadline_wall_ns=0), received_wall_ns=5) == 0  # none stays none
    headerless = replace(old, header=Header())
    assert local_deadline_ns(headerless, received_wall_ns=5) == old.deadline_wall_ns

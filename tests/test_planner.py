"""Ruckig plans: chained rest-to-rest segments within the Franka limits."""

from __future__ import annotations

import numpy as np
import pytest

from arm_agent.limits import FRANKA_HOME_Q, ArmLimits
from arm_agent.planner import LimitError, Planner
from shared.codec import decode, encode
from shared.messages import Trajectory

HOME = np.array(FRANKA_HOME_Q)


def random_q(rng: np.random.Generator, limits: ArmLimits, margin: float = 0.1) -> np.ndarray:
    return rng.uniform(limits.lower + margin, limits.upper - margin)


def pick_like_plan(planner: Planner, rng: np.random.Generator):
    limits = planner.limits
    a, b = random_q(rng, limits), random_q(rng, limits)
    return (
        planner.builder(HOME, 0.08)
        .move("pregrasp", a)
        .move("approach", b)
        .grip("close", 0.0)
        .hold("hold", 0.3)
        .move("lift", a)
        .grip("release", 0.08)
        .move("observe", HOME)
        .build()
    )


def max_abs_derivatives(plan, dt: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-joint max |dq|, |ddq| from Ruckig's own samples, |dddq| by differencing ddq."""
    t = np.arange(0.0, plan.duration_s, dt)
    v, a = [], []
    for ti in t:
        seg = plan.segment_at(float(ti))
        if seg.arm is None:
            v.append(np.zeros(7))
            a.append(np.zeros(7))
            continue
        _, vi, ai = seg.arm.at_time(float(ti) - seg.t0_s)
        v.append(vi)
        a.append(ai)
    v, a = np.array(v), np.array(a)
    jerk = np.abs(np.diff(a, axis=0)) / dt
    return np.abs(v).max(axis=0), np.abs(a).max(axis=0), jerk.max(axis=0)


@pytest.mark.parametrize(("seed", "speed"), [(0, 1.0), (1, 1.0), (2, 1.0), (3, 0.5), (4, 0.3)])
def test_every_sample_within_franka_limits_times_the_speed_factor(seed: int, speed: float) -> None:
    planner = Planner(ArmLimits(speed=speed))
    plan = pick_like_plan(planner, np.random.default_rng(seed))
    limits = planner.limits
    t, q, w = plan.sampled(rate_hz=500.0)
    assert np.all(q >= limits.lower - 1e-9) and np.all(q <= limits.upper + 1e-9)
    assert np.all((w >= 0.0) & (w <= limits.gripper_width_max_m + 1e-9))
    v, a, j = max_abs_derivatives(plan)
    # Time scaling by the speed factor s: velocity × s, acceleration × s², jerk × s³.
    assert np.all(v <= np.array(limits.dq_max) * speed * (1 + 1e-6))
    assert np.all(a <= np.array(limits.ddq_max) * speed**2 * (1 + 1e-6))
    # Differencing a piecewise-linear acceleration never exceeds its slope.
    assert np.all(j <= np.array(limits.dddq_max) * speed**3 * (1 + 1e-3))
    # At full speed some joint uses its full velocity: the limits are Franka's, not a timid guess.
    if speed == 1.0:
        assert np.any(v >= 0.99 * np.array(limits.dq_max))


def test_segments_are_single_point_to_point_sections_and_the_gripper_plans_alone() -> None:
    # No waypoints handed to Ruckig (the PyPI wheel sends those to a remote
    # service): every segment's trajectory is one section; the gripper has its
    # own one-DoF trajectory, so the arm is never synchronised to it.
    plan = pick_like_plan(Planner(), np.random.default_rng(2))
    for seg in plan.segments:
        for traj, dof in ((seg.arm, 7), (seg.gripper, 1)):
            if traj is not None:
                assert len(traj.profiles) == 1 and len(traj.intermediate_durations) == 1
                assert traj.degrees_of_freedom == dof


def test_segments_chain_at_rest_and_are_continuous() -> None:
    plan = pick_like_plan(Planner(), np.random.default_rng(7))
    for prev, nxt in zip(plan.segments, plan.segments[1:]):
        assert nxt.t0_s == pytest.approx(prev.t0_s + prev.duration_s)
        q_end, dq_end, w_end = prev.sample(prev.duration_s)
        q_start, dq_start, w_start = nxt.sample(0.0)
        np.testing.assert_allclose(q_end, q_start, atol=1e-9)
        np.testing.assert_allclose(dq_end, 0.0, atol=1e-9)
        np.testing.assert_allclose(dq_start, 0.0, atol=1e-9)
        assert w_end == pytest.approx(w_start, abs=1e-9)


def test_arm_and_gripper_move_in_separate_segments() -> None:
    plan = pick_like_plan(Planner(), np.random.default_rng(3))
    for seg in plan.segments:
        ts = np.linspace(0.0, seg.duration_s, 20)
        samples = [seg.sample(float(t)) for t in ts]
        widths = np.array([s[2] for s in samples])
        joints = np.array([s[0] for s in samples])
        if seg.arm is not None:
            np.testing.assert_allclose(widths, seg.width_start_m)
        if seg.gripper is not None:
            np.testing.assert_allclose(joints, np.broadcast_to(seg.q_start, joints.shape))
    close = next(s for s in plan.segments if s.name == "close")
    assert close.sample(close.duration_s)[2] == pytest.approx(0.0, abs=1e-9)


def test_speed_factor_scales_time_exactly() -> None:
    rng = np.random.default_rng(11)
    a = random_q(rng, ArmLimits())
    fast = Planner(ArmLimits(speed=0.8)).builder(HOME, 0.08).move("m", a).build()
    slow = Planner(ArmLimits(speed=0.4)).builder(HOME, 0.08).move("m", a).build()
    assert slow.duration_s == pytest.approx(2.0 * fast.duration_s, rel=1e-6)


def test_target_outside_a_joint_range_is_refused() -> None:
    q = HOME.copy()
    q[3] = 0.1  # joint 4 must stay below −0.0698 rad
    with pytest.raises(LimitError, match="joint4"):
        Planner().builder(HOME, 0.08).move("bad", q)


def test_path_outside_a_joint_range_is_refused() -> None:
    # Starting outside the range, the path's extrema (not the target) break it.
    start = HOME.copy()
    start[0] = 2.95
    with pytest.raises(LimitError, match="joint1 path"):
        Planner().builder(start, 0.08).move("back", HOME)


def test_gripper_width_outside_the_hand_is_refused() -> None:
    with pytest.raises(LimitError, match="gripper width"):
        Planner().builder(HOME, 0.08).grip("open", 0.1)


def test_trajectory_message_round_trips() -> None:
    plan = pick_like_plan(Planner(), np.random.default_rng(5))
    msg = plan.to_message(arm="panda", request_id="r1", stamp_ns=123, rate_hz=50.0)
    back = decode(encode(msg), Trajectory)
    assert back.segments == plan.names
    assert back.duration_s == pytest.approx(plan.duration_s)
    np.testing.assert_array_equal(back.q, msg.q)
    assert back.t_s[-1] == pytest.approx(plan.duration_s)
    np.testing.assert_allclose(back.q[-1], HOME, atol=1e-9)

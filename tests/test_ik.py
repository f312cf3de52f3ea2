"""Damped least-squares IK on the bundled Franka model."""

from __future__ import annotations

import numpy as np
import pytest

from arm_agent.franka import franka_spec
from arm_agent.ik import IkSolver, top_down_rotation, wrap_angle
from arm_agent.limits import ArmLimits


@pytest.fixture(scope="module")
def solver() -> IkSolver:
    return IkSolver(franka_spec().compile())


def random_top_down_targets(n: int, seed: int) -> list[tuple[np.ndarray, float]]:
    """Points over a table in front of the robot, 0.3–0.7 m out, 2–30 cm up."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        r, bearing = rng.uniform(0.3, 0.7), rng.uniform(-0.7, 0.7)
        p = np.array([r * np.cos(bearing), r * np.sin(bearing), rng.uniform(0.02, 0.3)])
        out.append((p, float(rng.uniform(-np.pi, np.pi))))
    return out


def assert_reaches(solver: IkSolver, q: np.ndarray, p: np.ndarray, yaw: float) -> None:
    pos, R = solver.fk(q)
    assert np.linalg.norm(pos - p) < 1e-3
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-2)  # approach straight down
    closing = R[:, 1]
    assert abs(abs(np.dot(closing[:2], [np.cos(yaw), np.sin(yaw)])) - 1.0) < 1e-3
    assert ArmLimits().within(q)


def test_random_reachable_top_down_targets(solver: IkSolver) -> None:
    iterations = []
    for p, yaw in random_top_down_targets(40, seed=1):
        res, used = solver.solve_top_down(p, yaw)
        assert res.ok, f"{p} yaw {yaw}: {res.reason}"
        assert abs(np.sin(used - yaw)) < 1e-9  # yaw or yaw + π
        assert_reaches(solver, res.q, p, used)
        iterations.append(res.iterations)
    assert np.median(iterations) <= 15


@pytest.mark.slow
def test_many_random_top_down_targets(solver: IkSolver) -> None:
    for p, yaw in random_top_down_targets(500, seed=2):
        res, used = solver.solve_top_down(p, yaw)
        assert res.ok, f"{p} yaw {yaw}: {res.reason}"
        assert_reaches(solver, res.q, p, used)


def test_yaw_plus_pi_when_joint7_would_leave_its_range(solver: IkSolver) -> None:
    p = np.array([0.5, 0.0, 0.1])
    blocked = None
    for yaw in np.arange(-np.pi, np.pi, 0.05):
        if not solver.solve(p, top_down_rotation(yaw)).ok:
            blocked = float(yaw)
            break
    assert blocked is not None, "some yaw must need joint 7 beyond ±2.8973 rad"
    res, used = solver.solve_top_down(p, blocked)
    assert res.ok
    assert abs(wrap_angle(used - blocked - np.pi)) < 1e-9
    assert_reaches(solver, res.q, p, used)


def test_out_of_reach_target_fails_with_a_reason(solver: IkSolver) -> None:
    res, _ = solver.solve_top_down(np.array([1.2, 0.0, 0.1]), 0.0)
    assert not res.ok
    assert "no solution" in res.reason
    assert ArmLimits().within(res.q)  # even a failed solve stays inside the ranges


def test_solving_leaves_the_sim_data_alone() -> None:
    import mujoco

    model = franka_spec().compile()
    sim = mujoco.MjData(model)
    sim.qpos[:7] = [0.1, -0.2, 0.3, -2.0, 0.1, 1.8, 0.5]
    before = sim.qpos.copy()
    res, _ = IkSolver(model).solve_top_down(np.array([0.45, 0.1, 0.15]), 0.3)
    assert res.ok
    np.testing.assert_array_equal(sim.qpos, before)

"""Time-optimal jerk-limited plans with Ruckig, as chained point-to-point segments.

A :class:`Plan` is a list of :class:`Segment` that start and end at rest:
either the arm moves (7 joints, one Ruckig instance) while the gripper holds,
or the gripper moves (its opening width, its own Ruckig instance so the arm is
not synchronised to it) while the arm holds, or both hold for a while.
Waypoints are never handed to Ruckig (``intermediate_positions`` in the PyPI
wheel calls a remote service); the chain of rest-to-rest segments replaces it.

The community Ruckig ignores ``min_position``/``max_position``, so every arm
segment's ``position_extrema`` is checked against the joint ranges here and a
breach raises :class:`LimitError`. No Zenoh and no MuJoCo in this module.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import ruckig

from arm_agent.limits import ARM_DOF, ArmLimits
from shared.errors import OracleGraspError
from shared.messages import Header, Trajectory

_TOL = 1e-6  # rad: the planner's rounding, not a margin


class PlanError(OracleGraspError):
    """Ruckig found no trajectory for a segment."""


class LimitError(PlanError):
    """A segment's target or its path between samples leaves a joint range."""


@dataclass(frozen=True, kw_only=True)
class Segment:
    """One rest-to-rest piece of a plan, starting at ``t0_s`` on the plan's clock."""

    name: str
    t0_s: float
    duration_s: float
    q_start: np.ndarray
    q_end: np.ndarray
    width_start_m: float
    width_end_m: float
    arm: ruckig.Trajectory | None = None
    gripper: ruckig.Trajectory | None = None

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, float]:
        """(q, dq, gripper width) at ``t_s`` seconds into this segment (clamped)."""
        t = min(max(t_s, 0.0), self.duration_s)
        if self.arm is not None:
            p, v, _ = self.arm.at_time(t)
            q, dq = np.asarray(p), np.asarray(v)
        else:
            q, dq = self.q_start, np.zeros(ARM_DOF)
        if self.gripper is not None:
            width = float(self.gripper.at_time(t)[0][0])
        else:
            width = self.width_start_m
        return q, dq, width


@dataclass(frozen=True, kw_only=True)
class Plan:
    segments: tuple[Segment, ...]
    starts: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "starts", np.array([s.t0_s for s in self.segments]))

    @property
    def duration_s(self) -> float:
        last = self.segments[-1]
        return last.t0_s + last.duration_s

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.segments]

    def segment_at(self, t_s: float) -> Segment:
        index = int(np.searchsorted(self.starts, t_s, side="right")) - 1
        return self.segments[min(max(index, 0), len(self.segments) - 1)]

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, float]:
        seg = self.segment_at(t_s)
        return seg.sample(t_s - seg.t0_s)

    def sampled(self, *, rate_hz: float = 100.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times (N,), joints (N, 7) and widths (N,) every 1/rate_hz s, ends included."""
        n = max(2, int(np.ceil(self.duration_s * rate_hz)) + 1)
        t = np.linspace(0.0, self.duration_s, n)
        q = np.empty((n, ARM_DOF))
        w = np.empty(n)
        for i, ti in enumerate(t):
            q[i], _, w[i] = self.sample(float(ti))
        return t, q, w

    def to_message(self, *, arm: str, request_id: str = "", stamp_ns: int, seq: int = 0, rate_hz: float = 100.0) -> Trajectory:
        t, q, w = self.sampled(rate_hz=rate_hz)
        return Trajectory(
            header=Header.now(seq=seq, stamp_ns=stamp_ns),
            arm=arm,
            request_id=request_id,
            segments=self.names,
            duration_s=self.duration_s,
            t_s=t,
            q=q,
            gripper_width_m=w,
        )


class Planner:
    """Builds plans within :class:`ArmLimits`; reuses its Ruckig instances."""

    def __init__(self, limits: ArmLimits | None = None) -> None:
        self.limits = limits or ArmLimits()
        self._arm = ruckig.Ruckig(ARM_DOF)
        self._arm_in = ruckig.InputParameter(ARM_DOF)
        v, a, j = self.limits.scaled_arm()
        self._arm_in.max_velocity, self._arm_in.max_acceleration, self._arm_in.max_jerk = v, a, j
        self._grip = ruckig.Ruckig(1)
        self._grip_in = ruckig.InputParameter(1)
        gv, ga, gj = self.limits.scaled_gripper()
        self._grip_in.max_velocity, self._grip_in.max_acceleration, self._grip_in.max_jerk = [gv], [ga], [gj]

    def arm_trajectory(self, q_from: np.ndarray, q_to: np.ndarray, *, name: str = "move") -> ruckig.Trajectory:
        """A rest-to-rest joint trajectory; raises LimitError or PlanError."""
        bad = self.limits.violation(q_to)
        if bad:
            raise LimitError(f"segment {name!r}: target {bad}")
        inp = self._arm_in
        inp.current_position = [float(x) for x in q_from]
        inp.target_position = [float(x) for x in q_to]
        traj = ruckig.Trajectory(ARM_DOF)
        self._calculate(self._arm, inp, traj, name)
        lower, upper = self.limits.q_lower, self.limits.q_upper
        for i, ext in enumerate(traj.position_extrema):
            if ext.min < lower[i] - _TOL or ext.max > upper[i] + _TOL:
                raise LimitError(
                    f"segment {name!r}: joint{i + 1} path spans [{ext.min:.4f}, {ext.max:.4f}] rad,"
                    f" outside [{lower[i]:.4f}, {upper[i]:.4f}]"
                )
        return traj

    def gripper_trajectory(self, w_from: float, w_to: float, *, name: str = "grip") -> ruckig.Trajectory:
        top = self.limits.gripper_width_max_m
        if not 0.0 <= w_to <= top + 1e-9:
            raise LimitError(f"segment {name!r}: gripper width {w_to:.4f} m outside [0, {top}]")
        inp = self._grip_in
        inp.current_position, inp.target_position = [float(w_from)], [float(w_to)]
        traj = ruckig.Trajectory(1)
        self._calculate(self._grip, inp, traj, name)
        return traj

    def builder(self, q_start: np.ndarray, width_start_m: float) -> "PlanBuilder":
        return PlanBuilder(self, np.asarray(q_start, dtype=float), float(width_start_m))

    @staticmethod
    def _calculate(otg: ruckig.Ruckig, inp: ruckig.InputParameter, traj: ruckig.Trajectory, name: str) -> None:
        try:
            result = otg.calculate(inp, traj)
        except RuntimeError as exc:  # Ruckig raises on invalid input (NaN, negative limits)
            raise PlanError(f"segment {name!r}: {exc}") from exc
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise PlanError(f"segment {name!r}: Ruckig returned {result}")


class PlanBuilder:
    """Chains segments: each one starts where the previous one ended, at rest."""

    def __init__(self, planner: Planner, q: np.ndarray, width_m: float) -> None:
        self._planner = planner
        self._q = q
        self._w = width_m
        self._t = 0.0
        self._segments: list[Segment] = []

    @property
    def q(self) -> np.ndarray:
        return self._q

    def move(self, name: str, q_to: np.ndarray) -> "PlanBuilder":
        q_to = np.asarray(q_to, dtype=float)
        traj = self._planner.arm_trajectory(self._q, q_to, name=name)
        return self._add(name, traj.duration, q_to, self._w, arm=traj)

    def grip(self, name: str, width_to_m: float) -> "PlanBuilder":
        traj = self._planner.gripper_trajectory(self._w, width_to_m, name=name)
        return self._add(name, traj.duration, self._q, float(width_to_m), gripper=traj)

    def hold(self, name: str, duration_s: float) -> "PlanBuilder":
        return self._add(name, float(duration_s), self._q, self._w)

    def build(self) -> Plan:
        if not self._segments:
            raise PlanError("an empty plan: add at least one segment")
        return Plan(segments=tuple(self._segments))

    def _add(self, name: str, duration: float, q_end: np.ndarray, w_end: float, **trajs) -> "PlanBuilder":
        seg = Segment(
            name=name, t0_s=self._t, duration_s=float(duration), q_start=self._q, q_end=q_end,
            width_start_m=self._w, width_end_m=w_end, **trajs,
        )
        self._segments.append(seg)
        self._q, self._w, self._t = q_end, w_end, self._t + float(duration)
        return self

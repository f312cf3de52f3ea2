"""Franka Panda limits: joints (Franka docs, "control parameters joint panda")
and the Franka Hand, plus the speed factor that scales a plan in time.

Joint values are rad, rad/s, rad/s², rad/s³ for joints 1..7; the gripper is
planned on its opening width (m, m/s, m/s², m/s³).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.errors import ConfigError

ARM_DOF = 7

FRANKA_Q_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
FRANKA_Q_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
FRANKA_DQ_MAX = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
FRANKA_DDQ_MAX = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
FRANKA_DDDQ_MAX = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)

# Franka Hand: fingers slide 0–0.04 m each, so the opening is 0–0.08 m; the
# hand's rated closing speed is 0.05 m/s per finger (0.1 m/s of opening).
GRIPPER_WIDTH_MAX_M = 0.08
GRIPPER_SPEED_MAX = 0.1
GRIPPER_ACCEL_MAX = 1.0
GRIPPER_JERK_MAX = 50.0

# The Franka home ("ready") posture: every joint well inside its range.
FRANKA_HOME_Q = (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)


@dataclass(frozen=True, kw_only=True)
class ArmLimits:
    """Kinematic limits of the arm and gripper at full speed.

    ``speed`` scales a plan in time: velocity × s, acceleration × s², jerk × s³,
    so a plan at ``speed=0.5`` follows the same path at half the pace and never
    exceeds the rated limits for any ``0 < s <= 1``.
    """

    q_lower: tuple[float, ...] = FRANKA_Q_LOWER
    q_upper: tuple[float, ...] = FRANKA_Q_UPPER
    dq_max: tuple[float, ...] = FRANKA_DQ_MAX
    ddq_max: tuple[float, ...] = FRANKA_DDQ_MAX
    dddq_max: tuple[float, ...] = FRANKA_DDDQ_MAX
    gripper_width_max_m: float = GRIPPER_WIDTH_MAX_M
    gripper_speed_max: float = GRIPPER_SPEED_MAX
    gripper_accel_max: float = GRIPPER_ACCEL_MAX
    gripper_jerk_max: float = GRIPPER_JERK_MAX
    speed: float = 0.5

    def __post_init__(self) -> None:
        for name in ("q_lower", "q_upper", "dq_max", "ddq_max", "dddq_max"):
            if len(getattr(self, name)) != ARM_DOF:
                raise ConfigError(f"ArmLimits.{name}: expected {ARM_DOF} values, got {len(getattr(self, name))}")
        if not all(lo < hi for lo, hi in zip(self.q_lower, self.q_upper)):
            raise ConfigError("ArmLimits: every q_lower must be below its q_upper")
        if not 0.0 < self.speed <= 1.0:
            raise ConfigError(f"ArmLimits.speed: expected a factor in (0, 1], got {self.speed}")

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.q_lower, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.q_upper, dtype=float)

    def scaled_arm(self) -> tuple[list[float], list[float], list[float]]:
        """Velocity, acceleration and jerk limits for the planner at ``speed``."""
        s = self.speed
        return (
            [v * s for v in self.dq_max],
            [a * s * s for a in self.ddq_max],
            [j * s**3 for j in self.dddq_max],
        )

    def scaled_gripper(self) -> tuple[float, float, float]:
        s = self.speed
        return self.gripper_speed_max * s, self.gripper_accel_max * s * s, self.gripper_jerk_max * s**3

    def within(self, q: np.ndarray, *, tol: float = 1e-6) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def violation(self, q: np.ndarray, *, tol: float = 1e-6) -> str:
        """'' when ``q`` is inside the ranges; else which joint breaks which bound."""
        for i, (value, lo, hi) in enumerate(zip(np.asarray(q, dtype=float), self.q_lower, self.q_upper)):
            if value < lo - tol or value > hi + tol:
                return f"joint{i + 1} at {value:.4f} rad outside [{lo:.4f}, {hi:.4f}]"
        return ""

"""Inverse kinematics by damped least squares on a MuJoCo model.

The solver owns its own ``MjData``: solving never disturbs a running sim.
Each iteration takes the 6-D error of the ``tcp`` site (position, and
orientation as a rotation vector), steps along the damped pseudo-inverse of
``mj_jacSite`` (λ ≈ 0.05), pulls towards a home posture in the Jacobian's
null space (so redundant joint 3 and 5 stay tidy) and clips to the joint
ranges.

Top-down grasps: the TCP's z axis points down the world −z and its y axis
(the fingers' closing direction) is at ``yaw`` from the world x axis. A
parallel gripper is symmetric, so ``yaw + π`` is the same grasp; the solver
tries first the one that turns joint 7 less from home, and the other when
that one finds no solution (joint 7 held at the end of its range).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from arm_agent.franka import ARM_JOINTS, TCP_SITE, require_id
from arm_agent.limits import FRANKA_HOME_Q, ArmLimits
from shared.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class IkConfig:
    damping: float = 0.05  # λ of the damped least squares
    max_iterations: int = 100
    tol_pos_m: float = 5e-4
    tol_rot_rad: float = 5e-3
    nullspace_gain: float = 0.2  # fraction of the way to home per iteration
    max_step_rad: float = 0.4  # per joint per iteration, keeps big errors stable
    limit_margin_rad: float = 0.02  # solutions stay this far inside the ranges

    def __post_init__(self) -> None:
        if self.damping <= 0 or self.max_iterations < 1 or self.tol_pos_m <= 0 or self.tol_rot_rad <= 0:
            raise ConfigError(f"IkConfig: damping, max_iterations, tol_pos_m and tol_rot_rad must be positive, got "
                              f"{self.damping}, {self.max_iterations}, {self.tol_pos_m}, {self.tol_rot_rad}")
        if not 0.0 <= self.nullspace_gain <= 1.0:
            raise ConfigError(f"IkConfig.nullspace_gain: expected [0, 1], got {self.nullspace_gain}")


@dataclass(frozen=True, kw_only=True)
class IkResult:
    ok: bool
    q: np.ndarray
    iterations: int
    pos_err_m: float
    rot_err_rad: float
    reason: str = ""


def top_down_rotation(yaw: float) -> np.ndarray:
    """R_world_tcp of a top-down grasp: z down, fingers closing along (cos yaw, sin yaw, 0)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])


def wrap_angle(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


class IkSolver:
    """DLS IK for the arm joints of ``model``, to the pose of ``site``."""

    def __init__(self, model: mujoco.MjModel, *, site: str = TCP_SITE, joints: tuple[str, ...] = ARM_JOINTS,
                 home_q: tuple[float, ...] = FRANKA_HOME_Q, limits: ArmLimits | None = None,
                 config: IkConfig | None = None) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.config = config or IkConfig()
        self.limits = limits or ArmLimits()
        self.site_id = require_id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        ids = [require_id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
        self.qpos_adr = np.array([model.jnt_qposadr[i] for i in ids])
        self.dof_adr = np.array([model.jnt_dofadr[i] for i in ids])
        self.home_q = np.asarray(home_q, dtype=float)
        margin = self.config.limit_margin_rad
        self._lo = self.limits.lower + margin
        self._hi = self.limits.upper - margin
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        _, R_home = self.fk(self.home_q)
        self._yaw_home = float(np.arctan2(R_home[1, 1], R_home[0, 1]))

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of the site in the world for joints ``q``."""
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site_id].copy(), self.data.site_xmat[self.site_id].reshape(3, 3).copy()

    def solve(self, p_world: np.ndarray, R_world: np.ndarray, *, q_seed: np.ndarray | None = None) -> IkResult:
        """Joints that put the site at ``p_world`` with orientation ``R_world``."""
        cfg = self.config
        q = np.clip(np.asarray(self.home_q if q_seed is None else q_seed, dtype=float), self._lo, self._hi)
        target_quat = _quat(R_world)
        lam2 = cfg.damping**2
        for it in range(1, cfg.max_iterations + 1):
            err = self._error(q, np.asarray(p_world, dtype=float), target_quat)
            pos_err, rot_err = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
            if pos_err < cfg.tol_pos_m and rot_err < cfg.tol_rot_rad:
                return IkResult(ok=True, q=q, iterations=it - 1, pos_err_m=pos_err, rot_err_rad=rot_err)
            J = self._jacobian()
            JJt = J @ J.T + lam2 * np.eye(6)
            J_pinv = J.T @ np.linalg.solve(JJt, np.eye(6))
            dq = J_pinv @ err
            # The exact projector: the damped one leaks the home pull into the task.
            null = np.eye(len(q)) - np.linalg.pinv(J) @ J
            dq += null @ (cfg.nullspace_gain * (self.home_q - q))
            dq = np.clip(dq, -cfg.max_step_rad, cfg.max_step_rad)
            q = np.clip(q + dq, self._lo, self._hi)
        err = self._error(q, np.asarray(p_world, dtype=float), target_quat)
        pos_err, rot_err = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
        ok = pos_err < cfg.tol_pos_m and rot_err < cfg.tol_rot_rad
        reason = "" if ok else f"no solution within {cfg.max_iterations} iterations (left {pos_err * 1000:.1f} mm, {np.degrees(rot_err):.1f}°)"
        return IkResult(ok=ok, q=q, iterations=cfg.max_iterations, pos_err_m=pos_err, rot_err_rad=rot_err, reason=reason)

    def solve_top_down(self, p_world: np.ndarray, yaw: float, *, q_seed: np.ndarray | None = None) -> tuple[IkResult, float]:
        """IK for a top-down grasp at ``yaw``; tries ``yaw + π`` too. Returns (result, yaw used)."""
        best: tuple[IkResult, float] | None = None
        for candidate in self.yaw_candidates(yaw):
            res = self.solve(p_world, top_down_rotation(candidate), q_seed=q_seed)
            if res.ok:
                return res, candidate
            if best is None or res.pos_err_m + res.rot_err_rad < best[0].pos_err_m + best[0].rot_err_rad:
                best = (res, candidate)
        return best  # type: ignore[return-value]

    def yaw_candidates(self, yaw: float) -> list[float]:
        """``yaw`` and ``yaw + π`` (wrapped), the one nearer the home yaw first."""
        # Joint 7 turns the hand about the vertical: at home (q7 = π/4) the
        # fingers close along yaw_home. Try first the one of the two symmetric
        # yaws that needs the smaller turn from home, so joint 7 stays central.
        a, b = wrap_angle(yaw), wrap_angle(yaw + np.pi)
        return sorted((a, b), key=lambda y: abs(wrap_angle(y - self._yaw_home)))

    def _error(self, q: np.ndarray, p_target: np.ndarray, target_quat: np.ndarray) -> np.ndarray:
        p, R = self.fk(q)
        err = np.empty(6)
        err[:3] = p_target - p
        q_cur = _quat(R)
        q_cur_inv = np.empty(4)
        mujoco.mju_negQuat(q_cur_inv, q_cur)
        q_err = np.empty(4)
        mujoco.mju_mulQuat(q_err, target_quat, q_cur_inv)
        mujoco.mju_quat2Vel(err[3:], q_err, 1.0)
        return err

    def _jacobian(self) -> np.ndarray:
        # fk() ran mj_kinematics; mj_comPos fills what mj_jacSite also needs.
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        return np.vstack((self._jacp[:, self.dof_adr], self._jacr[:, self.dof_adr]))


def _quat(R: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=float).reshape(9))
    return quat

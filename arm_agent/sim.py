"""Stepping the cell's MuJoCo world with the Franka's servos, paced to the wall clock.

:class:`Simulation` owns the ``MjData`` the world is simulated in; only the sim
thread touches it. It reads the arm (joints, gripper width, TCP pose) and
writes servo targets: ctrl of ``actuator1..7`` are joint angles (rad), ctrl of
``gripper`` the finger opening (m), as :mod:`arm_agent.franka` defines them.

``realtime`` is the pace: 1 = real time, 2 = twice as fast, 0 = as fast as
the CPU allows.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from arm_agent import franka
from arm_agent.world import sim_time_ns
from shared.errors import ConfigError

# Falling behind the wall clock by more than this re-anchors the pacing
# instead of racing to catch up (a paused debugger, a slow render).
_MAX_LAG_S = 0.1


class Simulation:
    """One world's model and data, with the arm's actuators and joints looked up once."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None, *, realtime: float = 1.0,
                 object_body: str | None = None) -> None:
        if realtime < 0:
            raise ConfigError(f"realtime: expected a factor >= 0 (0 = as fast as possible), got {realtime}")
        self.model = model
        self.data = data if data is not None else mujoco.MjData(model)
        self.realtime = realtime
        act, joint = mujoco.mjtObj.mjOBJ_ACTUATOR, mujoco.mjtObj.mjOBJ_JOINT
        self.arm_act = np.array([franka.require_id(model, act, n) for n in franka.ARM_ACTUATORS])
        self.grip_act = franka.require_id(model, act, franka.GRIPPER_ACTUATOR)
        joints = [franka.require_id(model, joint, n) for n in franka.ARM_JOINTS]
        fingers = [franka.require_id(model, joint, n) for n in franka.FINGER_JOINTS]
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in joints])
        self.dof_adr = np.array([model.jnt_dofadr[j] for j in joints])
        self.finger_adr = np.array([model.jnt_qposadr[j] for j in fingers])
        self.tcp_site = franka.require_id(model, mujoco.mjtObj.mjOBJ_SITE, franka.TCP_SITE)
        self.object_body = franka.require_id(model, mujoco.mjtObj.mjOBJ_BODY, object_body) if object_body else -1
        self._anchor: tuple[float, float] | None = None

    # ---------------------------------------------------------------- reading

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def time_ns(self) -> int:
        return sim_time_ns(self.data)

    def q(self) -> np.ndarray:
        return self.data.qpos[self.qpos_adr].copy()

    def dq(self) -> np.ndarray:
        return self.data.qvel[self.dof_adr].copy()

    def gripper_width(self) -> float:
        return float(self.data.qpos[self.finger_adr].sum())

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, quaternion w x y z) of the TCP in the world."""
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self.tcp_site])
        return self.data.site_xpos[self.tcp_site].copy(), quat

    def object_position(self) -> np.ndarray:
        if self.object_body < 0:
            raise ConfigError("this sim follows no object: give Simulation the object's body (object_body=)")
        return self.data.xpos[self.object_body].copy()

    def settled(self, *, tol_rad_s: float = 0.02) -> bool:
        return bool(np.all(np.abs(self.dq()) < tol_rad_s))

    # ---------------------------------------------------------------- writing

    def set_targets(self, q: np.ndarray, width_m: float) -> None:
        self.data.ctrl[self.arm_act] = q
        self.data.ctrl[self.grip_act] = width_m

    def hold_here(self) -> None:
        """Servo to where the arm is now (a stop)."""
        self.set_targets(self.q(), float(self.data.ctrl[self.grip_act]))

    def step(self, n: int = 1, *, realtime: float | None = None) -> None:
        """Advance ``n`` physics steps, then wait for the wall clock if paced."""
        mujoco.mj_step(self.model, self.data, nstep=n)
        self._pace(self.realtime if realtime is None else realtime)

    def _pace(self, realtime: float) -> None:
        if realtime <= 0:
            self._anchor = None
            return
        now = time.perf_counter()
        if self._anchor is None:
            self._anchor = (now, self.time_s)
            return
        wall0, sim0 = self._anchor
        ahead = (self.time_s - sim0) / realtime - (now - wall0)
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -_MAX_LAG_S:
            self._anchor = (now, self.time_s)

"""The plan of one top-down pick: IK for its key poses, Ruckig between them.

Segments, in order (each at rest at both ends):

    open      the gripper opens (only when it is not open already)
    pregrasp  to ``pregrasp_height_m`` above the grasp, fingers across the axis
    approach  straight down to the grasp height
    close     the gripper closes (its servo's force limit is the squeeze)
    lift      up by ``lift_height_m``
    hold      still for ``hold_s``: the success check watches the object here
    place     back down to just above the grasp height
    release   the gripper opens
    retreat   up to the pre-grasp pose
    observe   back to the observe pose

Grasp height: :func:`shared.hand.tcp_height` (a bit below the grasp
point, which lies on the object's top surface, where the depth was read; the
refined method checks what the fingers close on at that height). IK failures raise ``GraspRefused("ik", ...)``; joint-limit breaches
``GraspRefused("limits", ...)``. No sim stepping here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from arm_agent.deproject import GraspPoint
from arm_agent.ik import IkSolver, top_down_rotation
from arm_agent.limits import GRIPPER_WIDTH_MAX_M
from arm_agent.planner import LimitError, Plan, PlanBuilder, PlanError, Planner
from arm_agent.safety import GraspRefused
from shared.errors import ConfigError
from shared.hand import GRASP_DEPTH_M, MIN_TCP_HEIGHT_M, tcp_height


_OPEN_TOL_M = 1e-3  # a gripper this close to the open width is open: no "open" segment


@dataclass(frozen=True, kw_only=True)
class PickConfig:
    pregrasp_height_m: float = 0.12
    grasp_depth_m: float = GRASP_DEPTH_M
    min_tcp_height_m: float = MIN_TCP_HEIGHT_M
    lift_height_m: float = 0.15
    place_clearance_m: float = 0.01
    hold_s: float = 2.0
    success_lift_m: float = 0.08
    open_width_m: float = GRIPPER_WIDTH_MAX_M

    def __post_init__(self) -> None:
        for name in ("pregrasp_height_m", "grasp_depth_m", "min_tcp_height_m", "lift_height_m", "hold_s"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"PickConfig.{name}: expected a positive value, got {getattr(self, name)}")
        if self.lift_height_m < self.success_lift_m:
            raise ConfigError(f"PickConfig: lift_height_m {self.lift_height_m} must reach success_lift_m "
                              f"{self.success_lift_m}")
        if not 0.0 < self.open_width_m <= GRIPPER_WIDTH_MAX_M:
            raise ConfigError(f"PickConfig.open_width_m: expected (0, {GRIPPER_WIDTH_MAX_M}] m (the hand's "
                              f"opening), got {self.open_width_m}")


@dataclass(frozen=True, kw_only=True)
class PickPlan:
    plan: Plan
    yaw_rad: float  # the closing yaw used (the grasp's, or + π)
    p_grasp: np.ndarray  # (3,) TCP at the grasp, world m
    q_grasp: np.ndarray
    ik_s: float
    plan_s: float


def grasp_height(p_z: float, *, table_z_m: float, config: PickConfig) -> float:
    """TCP height (world m) for a grasp point on a surface at ``p_z``."""
    return table_z_m + tcp_height(p_z - table_z_m, grasp_depth_m=config.grasp_depth_m,
                                  min_tcp_height_m=config.min_tcp_height_m)


def plan_pick(target: GraspPoint, *, ik: IkSolver, planner: Planner, q_now: np.ndarray, width_now: float,
              observe_q: np.ndarray, table_z_m: float, config: PickConfig | None = None) -> PickPlan:
    """The whole pick, planned from where the arm is; raises GraspRefused."""
    cfg = config or PickConfig()
    x, y, z = (float(v) for v in target.p_world)
    z_grasp = grasp_height(z, table_z_m=table_z_m, config=cfg)
    heights = {
        "pregrasp": z_grasp + cfg.pregrasp_height_m,
        "grasp": z_grasp,
        "lift": z_grasp + cfg.lift_height_m,
        "place": z_grasp + cfg.place_clearance_m,
    }
    t0 = time.perf_counter()
    poses, yaw = _solve_poses(ik, x, y, heights, target.yaw_rad, seed=ik.home_q)
    t1 = time.perf_counter()
    plan = _chain(planner, poses, q_now=q_now, width_now=width_now, observe_q=observe_q, config=cfg)
    t2 = time.perf_counter()
    return PickPlan(plan=plan, yaw_rad=yaw, p_grasp=np.array([x, y, z_grasp]), q_grasp=poses["grasp"],
                    ik_s=t1 - t0, plan_s=t2 - t1)


def _solve_poses(ik: IkSolver, x: float, y: float, heights: dict[str, float], yaw: float,
                 *, seed: np.ndarray) -> tuple[dict[str, np.ndarray], float]:
    # One yaw for the whole pick (the fingers must not turn on the object);
    # the symmetric yaw + π is tried when any pose fails with the first.
    failure = ""
    for candidate in ik.yaw_candidates(yaw):
        R = top_down_rotation(candidate)
        poses: dict[str, np.ndarray] = {}
        q_seed = seed
        for name, z in heights.items():
            res = ik.solve(np.array([x, y, z]), R, q_seed=q_seed)
            if not res.ok:
                failure = f"no IK for the {name} pose at ({x:.3f}, {y:.3f}, {z:.3f}) m: {res.reason}"
                break
            poses[name] = q_seed = res.q
        else:
            return poses, candidate
    raise GraspRefused("ik", f"{failure} (yaw {np.degrees(yaw):.0f}° and {np.degrees(yaw) + 180:.0f}° tried)")


def start_open(planner: Planner, *, q_now: np.ndarray, width_now: float, config: PickConfig) -> PlanBuilder:
    """A builder from where the arm is, whose first segment opens the gripper when it is not open."""
    b = planner.builder(q_now, width_now)
    if width_now < config.open_width_m - _OPEN_TOL_M:
        b.grip("open", config.open_width_m)
    return b


def _chain(planner: Planner, poses: dict[str, np.ndarray], *, q_now: np.ndarray, width_now: float,
           observe_q: np.ndarray, config: PickConfig) -> Plan:
    try:
        return (
            start_open(planner, q_now=q_now, width_now=width_now, config=config)
            .move("pregrasp", poses["pregrasp"])
            .move("approach", poses["grasp"])
            .grip("close", 0.0)
            .move("lift", poses["lift"])
            .hold("hold", config.hold_s)
            .move("place", poses["place"])
            .grip("release", config.open_width_m)
            .move("retreat", poses["pregrasp"])
            .move("observe", observe_q)
            .build()
        )
    except LimitError as exc:
        raise GraspRefused("limits", str(exc)) from exc
    except PlanError as exc:
        raise GraspRefused("limits", f"no trajectory: {exc}") from exc

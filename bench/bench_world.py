"""Simulation speed of the cell, side by side with its baseline, in one run.

Baseline: the bundled Panda alone (no table, no object). Then the full cell
for each library object at rest, and the cell while the hand squeezes an
object (contacts on the pads). A full grasping scene (elliptic cones, implicitfast,
1–2 ms steps) stepped at 30–60 k steps/s on a 2-core machine before. Also: the time to build a scene and to export it.

    .venv/bin/python bench/bench_world.py [--steps N]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from arm_agent import franka
from arm_agent.ik import IkSolver
from arm_agent.objects import object_names
from arm_agent.world import World


def steps_per_s(model: mujoco.MjModel, data: mujoco.MjData, steps: int) -> float:
    start = time.perf_counter()
    mujoco.mj_step(model, data, steps)
    return steps / (time.perf_counter() - start)


def holding(world: World) -> World:
    """The cell with the hand closed on the box's sides (contacts on both pads)."""
    world.reset(seed=0, object_name="cardboard box")
    grasp = world.annotations_world()[0]
    yaw = float(np.arctan2(grasp.axis[1], grasp.axis[0]) + np.pi / 2)
    result, _ = IkSolver(world.model).solve_top_down(np.asarray(grasp.center), yaw)
    if not result.ok:
        raise SystemExit(f"no IK for the box grasp: {result.reason}")
    world.set_arm(result.q, gripper_width_m=franka.GRIPPER_MAX_WIDTH_M)
    world.data.ctrl[world.model.actuator(franka.GRIPPER_ACTUATOR).id] = 0.0
    world.step(400)
    return world


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000, help="steps per measurement (default: 20000)")
    args = parser.parse_args(argv)
    arm = franka.franka_spec().compile()
    arm_data = mujoco.MjData(arm)
    arm_data.ctrl[:7] = franka.HOME_Q
    baseline = steps_per_s(arm, arm_data, args.steps)
    print(f"{'model':<24} {'steps/s':>10} {'vs arm alone':>13} {'ngeom':>6}")
    print(f"{'arm alone (baseline)':<24} {baseline:>10.0f} {1.0:>13.2f} {arm.ngeom:>6}")
    world = World(seed=0)
    rates = []
    for name in object_names():
        start = time.perf_counter()
        world.reset(seed=0, object_name=name)
        build_s = time.perf_counter() - start
        rate = steps_per_s(world.model, world.data, args.steps)
        rates.append(rate)
        print(f"{name:<24} {rate:>10.0f} {rate / baseline:>13.2f} {world.model.ngeom:>6}   reset {build_s * 1e3:.0f} ms")
    held = holding(world)
    contacts = held.data.ncon
    rate = steps_per_s(held.model, held.data, args.steps)
    print(f"{'cell, box in the hand':<24} {rate:>10.0f} {rate / baseline:>13.2f} {held.model.ngeom:>6}   {contacts} contacts")
    start = time.perf_counter()
    sim_model = world.to_sim_model("sim")
    export_s = time.perf_counter() - start
    print(f"\nfull cell median {np.median(rates):.0f} steps/s (before: 30-60 k); "
          f"export {export_s * 1e3:.0f} ms, MJCF {len(sim_model.mjcf) / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

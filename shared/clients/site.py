"""Several cells and a pool of reasoners on one bus: their names, their agent processes, their picks.

Cell ``i`` of ``n`` (``n`` > 1) is its own world ``cell{i}``, arm
``panda{i}`` and camera ``cell{i}-overhead`` (the arm is told that its
scene's cameras carry the prefix ``cell{i}-`` on the bus). One cell keeps the
plain names (``cell``, ``panda``, ``overhead``). The reasoners are a pool:
any of them serves any cell, one request each.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

from shared.clients.launcher import AgentSpec


@dataclass(frozen=True, kw_only=True)
class WorkcellNames:
    world: str
    arm: str
    camera: str  # the overhead camera's name on the bus
    camera_prefix: str  # what the arm puts before its scene's camera names


def workcell_names(index: int, count: int) -> WorkcellNames:
    """The names of cell ``index`` (0-based) of ``count``."""
    if count == 1:
        return WorkcellNames(world="cell", arm="panda", camera="overhead", camera_prefix="")
    return WorkcellNames(world=f"cell{index}", arm=f"panda{index}", camera=f"cell{index}-overhead",
                     camera_prefix=f"cell{index}-")


def site_specs(opts, *, cells: int = 1, reasoners: int = 1, capacity: int = 1) -> list[AgentSpec]:
    """The agent processes of ``cells`` cells and ``reasoners`` reasoners on this machine, in start order
    (``opts``: :class:`shared.clients.demo.WorkcellOptions`)."""
    specs = []
    if opts.record is not None:
        specs.append(AgentSpec(name="recorder", argv=["record", "-o", str(opts.record)], role="recorder", stop_order=50))
    names = [workcell_names(i, cells) for i in range(cells)]
    for n in names:
        arm = ["arm", "--world", n.world, "--arm", n.arm, "--seed", str(opts.seed), "--realtime", str(opts.realtime),
               "--scene", opts.scene]
        arm += ["--camera-prefix", n.camera_prefix] if n.camera_prefix else []
        arm += ["--robot-mjcf", opts.robot_mjcf] if opts.robot_mjcf else []
        specs.append(AgentSpec(name=_suffixed("arm", n, cells), argv=arm, role="arm", ident=n.arm, stop_order=2))
    for n in names:
        specs.append(AgentSpec(name=_suffixed("camera", n, cells), role="camera", ident=n.camera, stop_order=0, argv=[
            "camera", "--source", "mujoco", "--world", n.world, "--camera", "overhead", "--name", n.camera,
            "--rate", str(opts.camera_rate_hz), "--sensor", opts.sensor]))
    reasoner = ["reasoner", "--oracle", opts.oracle, "--cameras", ",".join(n.camera for n in names),
                "--method", opts.method, "--capacity", str(capacity)]
    reasoner += ["--base-url", opts.base_url] if opts.base_url else []
    reasoner += ["--model", opts.model] if opts.model else []
    for j in range(reasoners):
        name = "reasoner" if reasoners == 1 else f"reasoner{j}"
        ident = [] if reasoners == 1 else ["--ident", name]
        specs.append(AgentSpec(name=name, argv=reasoner + ident, role="reasoner", ident=ident[-1] if ident else "*",
                               stop_order=1))
    return specs


def _suffixed(agent: str, names: WorkcellNames, cells: int) -> str:
    return agent if cells == 1 else f"{agent}-{names.world}"


def run_in_parallel(jobs: list[Callable[[], None]]) -> list[BaseException]:
    """Run each job on its own thread, wait for all; the exceptions they raised (each cell's picks go on when
    another cell fails)."""
    errors: list[BaseException] = []
    lock = threading.Lock()

    def guarded(job: Callable[[], None]) -> None:
        try:
            job()
        except BaseException as exc:  # noqa: BLE001 - handed back to the caller, who reports it
            with lock:
                errors.append(exc)

    threads = [threading.Thread(target=guarded, args=(job,), daemon=True) for job in jobs]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return errors

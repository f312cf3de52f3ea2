"""A workcell at its observe pose and the grasp a perfect reasoner would send:
for tests of the pick without a reasoner."""

from __future__ import annotations

import time

import numpy as np

from arm_agent.safety import Expectation, vet
from arm_agent.truth import annotated_grasp
from arm_agent.workcell import Workcell, WorkcellConfig

EXPECT = Expectation(request_id="t", not_before_ns=0)


def ready_workcell(name: str, seed: int) -> Workcell:
    """A workcell with object ``name`` (scene ``seed``), settled at the overhead observe pose."""
    workcell = Workcell(WorkcellConfig(seed=seed, object_name=name, realtime=0))
    assert workcell.at_observe() or workcell.run(workcell.plan_observe()).completed
    return workcell


def truth_grasp(workcell: Workcell, *, offset_world: np.ndarray | None = None):
    """The Grasp at the object's primary annotation (moved by ``offset_world``), for request "t"."""
    ann = workcell.world.annotations_world()[0]
    return annotated_grasp(workcell.world.model, workcell.world.data, center_world=np.array(ann.center),
                           axis_world=np.array(ann.axis), request_id="t", offset_world=offset_world)


def pick(workcell: Workcell, grasp):
    """Vet, plan and run ``grasp`` on ``workcell``; the PickOutcome."""
    point = vet(grasp, expect=EXPECT, workspace=workcell.workspace, arrived_wall_ns=time.time_ns())
    return workcell.run_pick(workcell.plan_pick(point))

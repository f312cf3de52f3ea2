"""The one place a client runs an agent's method in process.

Re-reasoning runs the reasoner's method on recorded frames with no bus in
between. ``shared`` imports no agent and no agent imports a client (the shape
of the house), so this module reaches the reasoner's in-process side by name,
as the command line dispatches its commands: :data:`METHOD_SIDE`. Only wire
types cross (``RgbdFrame``, ``GraspOptions``, ``Grasp``, ``SimModel``,
``SimState``) and JPEG bytes.

The method side provides ``add_arguments(parser)`` (the reasoner's own oracle
and method flags), ``KEY_HELP`` and ``from_args(args)``, a context manager
that is a :class:`Reasoner`.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Protocol

from shared.messages import Grasp, GraspOptions, RgbdFrame, SimModel, SimState

METHOD_SIDE = "reasoner_agent.in_process"


class Reasoner(Protocol):
    """The method, in process. ``label`` names it in the results ("geometric/v1, method refined")."""

    label: str

    def grasp(self, frame: RgbdFrame, *, request_id: str, options: GraspOptions | None, recorded: Grasp | None,
              model: SimModel | None, state: SimState | None, seq: int) -> tuple[Grasp, bytes | None, bool]:
        """(the new Grasp, its overlay JPEG or None, whether the oracle could not answer at all) for one
        recorded request on ``frame``. ``recorded`` is the grasp the recording holds (its method is kept
        unless another is asked for); ``model`` and ``state``, the simulated scene at the frame, if any.
        An oracle that cannot answer gives a failed Grasp that says so, as the agent's do."""
        ...

    def draw(self, frame: RgbdFrame, grasp: Grasp) -> bytes | None:
        """A recorded ``grasp`` drawn on ``frame`` the way a new one is (JPEG)."""
        ...


def method_side() -> ModuleType:
    """The reasoner's in-process side (:data:`METHOD_SIDE`)."""
    return importlib.import_module(METHOD_SIDE)

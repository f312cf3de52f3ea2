"""Which :class:`~shared.messages.SimState` describes a frame of a simulated world.

The camera renders the world's state of one instant and stamps the frame with
its sim time; the object may have moved since. The state that describes the
frame is the last one at or before the frame's stamp (the oldest one held when
every state held is later). The reasoner's scene hints and re-reasoning from
recordings both pick states this way. A :class:`WorldSnapshot` is a model and
one state of it: what a client gets after a reset, what a recording shows
at a frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from shared.messages import SimModel, SimState


@dataclass(frozen=True, kw_only=True)
class WorldSnapshot:
    """A simulated world at one instant: its model (annotations included) and a state of it."""

    model: SimModel
    state: SimState


def state_at(states: Sequence[SimState], stamp_ns: int) -> SimState | None:
    """The last of ``states`` (in stamp order) at or before ``stamp_ns``, else the
    first; None when there are none."""
    if not states:
        return None
    before = [s for s in states if s.header.stamp_ns <= stamp_ns]
    return before[-1] if before else states[0]

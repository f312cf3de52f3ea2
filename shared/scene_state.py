"""Which :class:`~shared.messages.SimState` describes a frame of a simulated world.

The camera renders the world's state of one instant and stamps the frame with
its sim time; the object may have moved since. The state that describes the
frame is the last one at or before the frame's stamp (the oldest one held when
every state held is later). The reasoner's scene hints and re-reasoning from
recordings both pick states this way.
"""

from __future__ import annotations

from collections.abc import Sequence

from shared.messages import SimState


def state_at(states: Sequence[SimState], stamp_ns: int) -> SimState | None:
    """The last of ``states`` (in stamp order) at or before ``stamp_ns``, else the
    first; None when there are none."""
    if not states:
        return None
    before = [s for s in states if s.header.stamp_ns <= stamp_ns]
    return before[-1] if before else states[0]

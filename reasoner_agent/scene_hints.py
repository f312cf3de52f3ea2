"""Scene hints for the annotation oracle: the simulated object's ground-truth
grasps, projected into the frame a grasp is computed on.

Only the ``annotation`` oracle reads hints (LMM and geometric oracles must
not see the ground truth), so the agent builds this only for it. It keeps a
short ring of each world's :class:`~shared.messages.SimState` (the pose at
the frame's sim time, not the latest, since the object may have moved since)
and takes the world's :class:`~shared.messages.SimModel` from the model
cache (:class:`~shared.sim_models.SimModels`), on the worker thread.
"""

from __future__ import annotations

from reasoner_agent.grasp_wire import frame_ref
from reasoner_agent.oracles.base import SceneHint
from reasoner_agent.rings import StampedRings
from shared.annotations import AnnotationError, project_annotations
from shared.messages import RgbdFrame, SimState
from shared.sim_models import SimModels

STATE_RING = 64  # the arm puts SimState at 40 Hz: 1.6 s of history


class SceneHints:
    """Subscribes to ``sim/*/state``; :meth:`hint_for` answers per frame."""

    def __init__(self, rt, *, fetch_timeout_s: float = 5.0, state_wait_s: float = 2.0) -> None:
        self.rt = rt
        self.state_wait_s = state_wait_s  # a frame may come before the first state of its world
        self.states: StampedRings[SimState] = StampedRings(ring=STATE_RING, key_of=lambda state: state.world)
        self.models = SimModels(rt, fetch_timeout_s=fetch_timeout_s)

    def start(self) -> None:
        self.rt.subscribe(self.rt.keys.sim_state("*"), SimState, lambda _key, state: self.states.put(state))

    def hint_for(self, frame: RgbdFrame) -> tuple[SceneHint | None, str]:
        """(hint, "") or (None, why not): no world named, no state yet, no model."""
        world = frame.world or self._only_world()
        if not world:
            return None, "the frame names no world and no SimState was seen (is the arm agent running?)"
        state = self.states.last_until(world, frame.header.stamp_ns, wait_s=self.state_wait_s, stop=self.rt.stop)
        if state is None:
            return None, f"no SimState of world {world!r} yet on {self.rt.keys.sim_state(world)}"
        model = self.models.get(world, state.model_id)
        if model is None:
            return None, f"no SimModel {state.model_id!r} from {self.rt.keys.sim_model(world)}"
        try:
            return project_annotations(model, state.qpos, frame_ref(frame)), ""
        except AnnotationError as exc:
            return None, str(exc)

    def _only_world(self) -> str:
        worlds = self.states.wait_any(wait_s=self.state_wait_s, stop=self.rt.stop)
        return worlds[0] if len(worlds) == 1 else ""

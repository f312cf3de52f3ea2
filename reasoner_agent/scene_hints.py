"""Scene hints for the annotation oracle: the simulated object's ground-truth
grasps, projected into the frame a grasp is computed on.

Only the ``annotation`` oracle reads hints (LMM and geometric oracles must
not see the ground truth), so the agent builds this only for it. It keeps a
short ring of each world's :class:`~shared.messages.SimState` (the pose at
the frame's sim time, not the latest, since the object may have moved since)
and fetches the world's :class:`~shared.messages.SimModel` from its
queryable once per ``model_id``, on the worker thread.
"""

from __future__ import annotations

import logging
import threading
from collections import deque

from reasoner_agent.grasp_wire import frame_ref
from reasoner_agent.oracles.base import SceneHint
from shared import codec
from shared.annotations import AnnotationError, project_annotations
from shared.errors import SchemaError
from shared.messages import RgbdFrame, SimModel, SimState
from shared.scene_state import state_at

STATE_RING = 64  # at 100 Hz state, 0.64 s of history
MODEL_CACHE = 4


class SceneHints:
    """Subscribes to ``sim/*/state``; :meth:`hint_for` answers per frame."""

    def __init__(self, rt, *, fetch_timeout_s: float = 5.0, state_wait_s: float = 2.0) -> None:
        self.rt = rt
        self.fetch_timeout_s = fetch_timeout_s
        self.state_wait_s = state_wait_s  # a frame may come before the first state of its world
        self.log = logging.getLogger("oracle.reasoner.hints")
        self._states: dict[str, deque[SimState]] = {}
        self._models: dict[str, SimModel] = {}  # model_id -> model
        self._lock = threading.Condition()

    def start(self) -> None:
        self.rt.subscribe(self.rt.keys.sim_state("*"), SimState, self._on_state)

    def _on_state(self, _key: str, state: SimState) -> None:
        with self._lock:
            ring = self._states.setdefault(state.world, deque(maxlen=STATE_RING))
            ring.append(state)
            self._lock.notify_all()

    def state_at(self, world: str, stamp_ns: int, *, wait_s: float = 0.0) -> SimState | None:
        """The last state of ``world`` at or before ``stamp_ns`` (else its oldest
        held), waiting up to ``wait_s`` for the world's first state."""
        with self._lock:
            self._lock.wait_for(lambda: bool(self._states.get(world)) or self.rt.stop.is_set(), timeout=wait_s)
            ring = list(self._states.get(world, ()))
        return state_at(ring, stamp_ns)

    def hint_for(self, frame: RgbdFrame) -> tuple[SceneHint | None, str]:
        """(hint, "") or (None, why not): no world named, no state yet, no model."""
        world = frame.world or self._only_world(wait_s=self.state_wait_s)
        if not world:
            return None, "the frame names no world and no SimState was seen (is the arm agent running?)"
        state = self.state_at(world, frame.header.stamp_ns, wait_s=self.state_wait_s)
        if state is None:
            return None, f"no SimState of world {world!r} yet on {self.rt.keys.sim_state(world)}"
        model = self._model(world, state.model_id)
        if model is None:
            return None, f"no SimModel {state.model_id!r} from {self.rt.keys.sim_model(world)}"
        try:
            return project_annotations(model, state.qpos, frame_ref(frame)), ""
        except AnnotationError as exc:
            return None, str(exc)

    def _only_world(self, *, wait_s: float) -> str:
        with self._lock:
            self._lock.wait_for(lambda: bool(self._states) or self.rt.stop.is_set(), timeout=wait_s)
            worlds = list(self._states)
        return worlds[0] if len(worlds) == 1 else ""

    def _model(self, world: str, model_id: str) -> SimModel | None:
        if model_id in self._models:
            return self._models[model_id]
        key = self.rt.keys.sim_model(world)
        try:
            for reply in self.rt.session.get(key, timeout=self.fetch_timeout_s):
                if reply.ok is None:
                    continue
                model = codec.decode(reply.ok.payload.to_bytes(), SimModel)
                if model.model_id == model_id:
                    self._remember(model)
                    return model
                self.log.info("%s answered model %s, the state names %s", key, model.model_id, model_id)
                self._remember(model)
        except SchemaError as exc:
            self.log.error("malformed SimModel from %s: %s", key, exc)
        return self._models.get(model_id)

    def _remember(self, model: SimModel) -> None:
        self._models[model.model_id] = model
        while len(self._models) > MODEL_CACHE:
            self._models.pop(next(iter(self._models)))

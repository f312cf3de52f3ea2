"""The worlds' SimModels, fetched from each world's queryable and kept by ``model_id``.

The camera renders a state with the model that state names, the annotation
hints project a frame with it, and a client hands it out after a reset: all
ask :class:`SimModels` for ``(world, model_id)``. A miss is one typed query
(:meth:`~shared.session.AgentRuntime.query`: a malformed reply is counted
and dropped, a reply error logged once); whatever model the world answers is
kept, so a reply for the next scene serves the states that follow.
"""

from __future__ import annotations

from shared.memo import Memo
from shared.messages import SimModel

MODEL_CACHE_SIZE = 4  # scenes kept; a SimModel is a few MB (MJCF and meshes inline)


class SimModels:
    """SimModels by (world, model_id), fetched over ``rt`` on a miss. Thread-safe."""

    def __init__(self, rt, *, fetch_timeout_s: float = 5.0, size: int = MODEL_CACHE_SIZE) -> None:
        if fetch_timeout_s <= 0:
            raise ValueError(f"fetch timeout {fetch_timeout_s} s: expected > 0")
        self.rt = rt
        self.fetch_timeout_s = fetch_timeout_s
        self._models: Memo[SimModel] = Memo(size)

    def get(self, world: str, model_id: str) -> SimModel | None:
        """The model ``model_id`` of ``world``: held, or fetched now; None when the
        world does not answer in time or answers with another model (kept too)."""
        held = self._models.peek((world, model_id))
        if held is not None:
            return held
        model = self.fetch(world)
        if model is None or model.model_id == model_id:
            return model
        self.rt.log.info("%s answered model %s; the state names %s", self.rt.keys.sim_model(world),
                         model.model_id, model_id)
        return None

    def fetch(self, world: str, *, timeout_s: float | None = None) -> SimModel | None:
        """The model ``world`` serves now (kept), or None when it does not answer within
        ``timeout_s`` (default: the cache's ``fetch_timeout_s``)."""
        wait_s = self.fetch_timeout_s if timeout_s is None else timeout_s
        model = self.rt.query(self.rt.keys.sim_model(world), SimModel, timeout_s=wait_s)
        if model is not None:
            self._models.put((world, model.model_id), model)
        return model

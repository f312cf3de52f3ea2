"""The reasoner in process, for a client that brings its own frames (re-reasoning
from recordings): the agent's job (:func:`~reasoner_agent.reasoning.reason_on_frame`)
and its overlay, without the bus. The annotation oracle's scene hint comes from
the recorded scene instead of the world's live state and model.
"""

from __future__ import annotations

import argparse

import cv2

from reasoner_agent.grasp_wire import frame_ref, result_from_grasp
from reasoner_agent.method.config import MethodConfig
from reasoner_agent.oracles import make_oracle
from reasoner_agent.oracles.base import SceneHint
from reasoner_agent.overlay import overlay_jpeg
from reasoner_agent.prompts import load_prompts
from reasoner_agent.reasoning import Method, reason_on_frame
from shared.annotations import AnnotationError, project_annotations
from shared.cell.rereason.recorded import Job, Scene
from shared.cell.rereason.run import NewGrasp
from shared.errors import SchemaError
from shared.images import decode_rgb
from shared.messages import Grasp, GraspOptions, RgbdFrame, replace

OVERLAY_QUALITY = 85


class InProcessReasoner:
    """A :class:`shared.cell.rereason.run.Reasoner`: one oracle, one prompt set, one
    method config. A context manager: the oracle's connections close on exit."""

    def __init__(self, method: Method, *, scene_hints: bool, mode: str | None = None,
                 refinements: list[str] | None = None) -> None:
        """``mode``: the method every request runs (paper, refined), with ``refinements``
        (refined; None = every one); None = the method each recorded grasp names."""
        self.method, self.mode, self.refinements = method, mode, refinements
        self.scene_hints = scene_hints  # the annotation oracle only: the others must not see the ground truth
        oracle = method.oracle
        name = f"{oracle.name}/{oracle.model}" if oracle.model else oracle.name
        self.label = f"{name}, method {mode}" if mode else name
        if mode == "refined" and refinements is not None:
            self.label += f" ({', '.join(refinements) or 'no refinements'})"

    @classmethod
    def from_args(cls, args: argparse.Namespace, *, options: dict,
                  refinements: list[str] | None = None) -> "InProcessReasoner":
        """From the reasoner's oracle, method and schedule flags; raises ConfigError."""
        config = MethodConfig(schedule=args.schedule, max_in_flight=args.max_in_flight, method=args.method or "paper")
        prompts = load_prompts(args.prompts)
        method = Method(oracle=make_oracle(args.oracle, **options), prompts=prompts, config=config)
        return cls(method, scene_hints=args.oracle == "annotation", mode=args.method, refinements=refinements)

    def __enter__(self) -> "InProcessReasoner":
        return self

    def __exit__(self, *exc: object) -> None:
        self.method.oracle.close()

    def grasp(self, frame: RgbdFrame, *, job: Job, scene: Scene | None, seq: int) -> NewGrasp:
        hints = (lambda f: _hint(f, scene)) if self.scene_hints else None
        options = self._options(job)
        done = reason_on_frame(self.method, frame, request_id=job.request_id, options=options, seq=seq, timings={},
                               hints=hints)
        overlay = overlay_jpeg(done.rgb, done.result, quality=OVERLAY_QUALITY) if done.result is not None else None
        return NewGrasp(grasp=done.grasp, overlay=overlay, unreachable=done.oracle_failed)

    def _options(self, job: Job) -> GraspOptions | None:
        """The request's options, run with ``mode`` when one is set, else with the method and
        refinements the recorded grasp says made it (so the same oracle makes the same grasp)."""
        asked = job.request.options if job.request is not None else None
        if self.mode is not None:
            method, refinements = self.mode, self.refinements if self.mode == "refined" else None
        elif job.grasp is not None and job.grasp.method:
            method = job.grasp.method
            refinements = list(job.grasp.refinements) if method == "refined" else None
        else:
            return asked
        return replace(asked or GraspOptions(), method=method, refinements=refinements)

    def draw(self, frame: RgbdFrame, grasp: Grasp) -> bytes | None:
        try:
            rgb = decode_rgb(frame.rgb)
            return overlay_jpeg(rgb, result_from_grasp(grasp, r_ee_m=self.method.config.r_ee_m),
                                quality=OVERLAY_QUALITY)
        except (SchemaError, cv2.error, RuntimeError, ValueError):
            return None  # a picture is not worth failing a comparison for


def _hint(frame: RgbdFrame, scene: Scene | None) -> tuple[SceneHint | None, str]:
    if scene is None:
        return None, "the recording holds no SimModel and SimState for this frame (record oracle/sim/** too)"
    try:
        return project_annotations(scene.model, scene.state.qpos, frame_ref(frame)), ""
    except AnnotationError as exc:
        return None, str(exc)

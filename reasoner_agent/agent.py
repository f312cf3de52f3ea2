"""The reasoner agent: frames and grasp requests in, grasps out, over Zenoh.

- ``oracle/camera/*/rgbd``: frames go into a :class:`FrameStore` (a small
  ring per camera; never a growing queue), from the Zenoh thread.
- ``oracle/request/*``: requests are served in arrival order on one worker
  thread (never in a Zenoh callback; a bounded queue,
  :mod:`~reasoner_agent.requests`): the first frame of the camera with
  ``stamp >= not_before``, ORACLE-Grasp with the request's options, then
- ``oracle/grasp/{camera}``: the Grasp, and ``oracle/viz/{camera}/grasp``:
  the overlay JPEG. A queryable on ``oracle/grasp/**`` answers the latest
  grasp of each camera (``complete=False``, so several reasoners all answer).
- ``--continuous``: when idle, the latest unseen frame, grasps with
  ``request_id`` "".

Every request is answered: a missed deadline, a frame that never came, an
oracle that cannot answer, all give a ``status="failed"`` Grasp whose
``error`` says so. Skipped picks are counted in the Grasp.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
import zenoh

from reasoner_agent.frames import DEFAULT_RING, MAX_RING, FrameStore
from reasoner_agent.grasp_wire import failed_grasp, grasp_message
from reasoner_agent.method.config import MethodConfig
from reasoner_agent.method.pipeline import predict_grasp
from reasoner_agent.method.result import GraspResult
from reasoner_agent.oracles.base import Oracle, OracleError
from reasoner_agent.overlay import overlay_jpeg
from reasoner_agent.overlay_outcomes import PickOutcomes
from reasoner_agent.prompts import Prompts, load_prompts
from reasoner_agent.requests import Pending, RequestQueue
from reasoner_agent.scene_hints import SceneHints
from shared import codec
from shared.errors import ConfigError, SchemaError
from shared.images import decode_depth_m, decode_rgb
from shared.messages import Grasp, GraspRequest, RgbdFrame

OVERLAY_ENCODING = "image/jpeg"
# What a job makes: the Grasp, and the image and result its overlay is drawn from (None: no overlay).
Outcome = tuple[Grasp, "np.ndarray | None", "GraspResult | None"]


def describe_grasp(grasp: Grasp) -> str:
    """One log phrase for an ``ok`` grasp, naming its pixel as the Grasp and the demo do (the grasp pixel;
    the refined one, where depth refinement moved it, comes second)."""
    u, v = grasp.pixel
    ru, rv = grasp.refined_pixel
    refined = f", refined ({ru:.0f}, {rv:.0f}) at {grasp.depth_m:.3f} m" if grasp.depth_m > 0 else ""
    early = "stopped early" if grasp.stopped_early else "no early stop"
    where = f"{grasp.frame.camera} frame {grasp.frame.header.seq}"
    return (f"grasp {grasp.request_id!r} on {where}: pixel ({u:.0f}, {v:.0f}) {math.degrees(grasp.angle_rad):+.0f}°{refined}, {grasp.queries} queries ({grasp.skipped_picks} "
            f"skipped), {early}, {grasp.timings_s.get('total', 0.0):.2f} s")


@dataclass(frozen=True, kw_only=True)
class ReasonerConfig:
    """How the agent serves. ``cameras`` empty = every camera on the bus.
    ``frame_wait_s``: how long a request waits for its frame (a sooner
    deadline cuts it). ``max_pending``: requests queued at most; more are
    answered failed (when the job in progress ends). ``scene_hints``: project the simulated
    object's annotations into each frame (the annotation oracle only)."""

    cameras: tuple[str, ...] = ()
    continuous: bool = False
    frame_ring: int = DEFAULT_RING
    frame_wait_s: float = 10.0
    max_pending: int = 32
    overlay: bool = True
    overlay_quality: int = 80
    scene_hints: bool = False
    method: MethodConfig = field(default_factory=MethodConfig)

    def __post_init__(self) -> None:
        if not 1 <= self.frame_ring <= MAX_RING:
            raise ConfigError(f"frame_ring {self.frame_ring}: expected 1..{MAX_RING} frames per camera")
        if self.frame_wait_s <= 0:
            raise ConfigError(f"frame_wait_s {self.frame_wait_s}: expected > 0 seconds")
        if not 1 <= self.max_pending <= 10_000:
            raise ConfigError(f"max_pending {self.max_pending}: expected 1..10000 requests")
        if not 1 <= self.overlay_quality <= 100:
            raise ConfigError(f"overlay_quality {self.overlay_quality}: expected 1..100")


class ReasonerAgent:
    """Serves one oracle on one runtime (the session is injected: tests hand a
    loopback one). ``start()`` declares everything and starts the worker;
    ``stop()`` joins it; ``run()`` does both around ``rt.wait()``."""

    def __init__(self, rt, oracle: Oracle, *, config: ReasonerConfig | None = None,
                 prompts: Prompts | None = None) -> None:
        self.rt, self.oracle = rt, oracle
        self.config = config or ReasonerConfig()
        self.prompts = prompts or load_prompts()
        self.frames = FrameStore(ring=self.config.frame_ring)
        self.hints = SceneHints(rt) if self.config.scene_hints else None
        self.log = rt.log
        self.served = 0
        self.stopped_early = 0  # grasps whose run stopped early (the paper reports 89 %)
        self.requests = RequestQueue(max_pending=self.config.max_pending, log=rt.log)
        self._latest: dict[str, tuple[str, bytes]] = {}  # camera -> (key, encoded Grasp)
        self._latest_lock = threading.Lock()
        self._seq = 0
        self._seen: dict[str, int] = {}
        self._worker: threading.Thread | None = None
        self.outcomes = PickOutcomes(rt, publish=self._put_overlay, quality=self.config.overlay_quality)

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        keys = self.rt.keys
        # Requests and the queryable first: a client that sees its frames
        # arrive (declared last, on the same session) knows the rest is up.
        cameras = self.config.cameras or ("*",)
        for cam in cameras:
            self.rt.subscribe(keys.request(cam), GraspRequest, self.requests.offer)
        self.rt.declare(self.rt.session.declare_queryable(keys.grasp_all(), self._on_query, complete=False))
        if self.hints is not None:
            self.hints.start()
        if self.config.overlay:
            self.outcomes.start()
        for cam in cameras:
            self.rt.subscribe(keys.camera_rgbd(cam), RgbdFrame, self._on_frame)
        self._worker = threading.Thread(target=self._work, name="reasoner-worker", daemon=True)
        self._worker.start()
        self.log.info("reasoner: oracle %s/%s, cameras %s, %s", self.oracle.name, self.oracle.model,
                      ",".join(self.config.cameras) or "all", "continuous" if self.config.continuous else "on request")

    def stop(self, timeout_s: float = 10.0) -> None:
        self.rt.stop.set()
        self.requests.notify()
        self.frames.wake()
        if self._worker is not None:
            self._worker.join(timeout_s)
        self.outcomes.stop()
        self.log.info("reasoner: served %d grasps, %d stopped early, %d requests dropped",
                      self.served, self.stopped_early, self.dropped_requests)

    @property
    def dropped_requests(self) -> int:
        """Requests refused for a full queue (answered failed)."""
        return self.requests.dropped

    def __enter__(self) -> "ReasonerAgent":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def run(self) -> None:
        self.start()
        try:
            self.rt.wait()
        finally:
            self.stop()

    # ------------------------------------------------------------------ Zenoh callbacks (quick)

    def _on_frame(self, _key: str, frame: RgbdFrame) -> None:
        self.frames.put(frame)
        if self.config.continuous:
            self.requests.notify()

    def _on_query(self, query: zenoh.Query) -> None:
        with self._latest_lock:
            latest = list(self._latest.values())
        for key, payload in latest:
            if query.key_expr.intersects(key):
                query.reply(key, payload, encoding=codec.zenoh_encoding(Grasp))

    # ------------------------------------------------------------------ worker

    def _work(self) -> None:
        while not self.rt.stop.is_set():
            self._answer_refused()
            item, frame = self._next_job()
            if item is None and frame is None:
                continue
            try:
                if item is not None:
                    out = self._serve(item)
                else:
                    self._seen[frame.camera] = frame.header.seq
                    out = self._grasp(frame, request_id="", options=None, timings={}, deadline_ns=0)
            except Exception as exc:  # noqa: BLE001 - a bug in one job must not stop the agent, and is answered
                self.log.exception("reasoner: job failed")
                request_id, camera = (item.request.request_id, item.request.camera) if item else ("", frame.camera)
                error = f"internal error in the reasoner ({type(exc).__name__}: {exc}); see its log"
                out = (self._failed(None, request_id, error, {}, camera=camera), None, None)
            try:
                self._publish(*out)
            except zenoh.ZError as exc:
                self.log.error("reasoner: could not publish grasp %r: %s", out[0].request_id, exc)

    def _answer_refused(self) -> None:
        while (req := self.requests.pop_refused()) is not None:
            error = (f"the reasoner is busy: {self.config.max_pending} requests were already pending "
                     "(max_pending); ask again later")
            try:
                self._publish(*self._fail(req, error, {}))
            except zenoh.ZError as exc:
                self.log.error("reasoner: could not publish refusal %r: %s", req.request_id, exc)

    def _next_job(self) -> tuple[Pending | None, RgbdFrame | None]:
        """A pending request first; in continuous mode, else the latest unseen frame (None, None: nothing yet,
        or refusals to answer first)."""
        item = self.requests.next(other_work=lambda: self.rt.stop.is_set() or self._unseen() is not None,
                                  timeout_s=1.0)
        if item is not None or self.requests.has_refused():
            return item, None
        return None, self._unseen()

    def _unseen(self) -> RgbdFrame | None:
        if not self.config.continuous:
            return None
        for cam in self.frames.cameras():
            frame = self.frames.latest(cam)
            if frame is not None and self._seen.get(cam) != frame.header.seq:
                return frame
        return None

    def _serve(self, item: Pending) -> Outcome:
        req = item.request
        queued_s = time.monotonic() - item.received_s
        deadline_ns = item.deadline_ns
        if deadline_ns and time.time_ns() > deadline_ns:
            late_s = (time.time_ns() - deadline_ns) / 1e9
            return self._fail(req, f"deadline passed {late_s:.2f} s before the request could be served "
                                   f"(it waited {queued_s:.2f} s behind other requests)", {"queue": queued_s})
        wait_s = self.config.frame_wait_s
        if deadline_ns:
            wait_s = min(wait_s, (deadline_ns - time.time_ns()) / 1e9)
        t0 = time.monotonic()
        frame = self.frames.first_since(req.camera, req.not_before_ns, timeout_s=wait_s, stop=self.rt.stop)
        timings = {"queue": queued_s, "frame_wait": time.monotonic() - t0}
        if frame is None:
            latest = self.frames.latest(req.camera)
            seen = f"latest stamp {latest.header.stamp_ns}" if latest else "no frame of it at all"
            return self._fail(req, f"no frame of camera {req.camera!r} with stamp >= {req.not_before_ns} "
                                   f"within {wait_s:.2f} s ({seen}; is its camera agent running?)", timings)
        return self._grasp(frame, request_id=req.request_id, options=req.options, timings=timings,
                           deadline_ns=deadline_ns)

    def _grasp(self, frame: RgbdFrame, *, request_id: str, options, timings: dict[str, float],
               deadline_ns: int) -> Outcome:
        """(Grasp, rgb, result) for one frame; result None when the method did not run."""
        t0 = time.monotonic()
        try:
            rgb = decode_rgb(frame.rgb)
            depth = decode_depth_m(frame.depth) if frame.depth is not None else None
        except SchemaError as exc:
            return self._failed(frame, request_id, f"frame {frame.header.seq} does not decode: {exc}", timings), None, None
        timings = {**timings, "decode": time.monotonic() - t0}
        hint, no_hint = None, ""
        if self.hints is not None:
            t0 = time.monotonic()
            hint, no_hint = self.hints.hint_for(frame)  # may wait for the world's state and model
            timings["hint"] = time.monotonic() - t0
            if hint is None:
                self.log.warning("reasoner: no scene hint for frame %d of %s: %s", frame.header.seq, frame.camera, no_hint)
        try:
            result = predict_grasp(rgb, oracle=self.oracle, depth=depth, intrinsics=frame.intrinsics,
                                   options=options, config=self.config.method, prompts=self.prompts, hint=hint)
        except OracleError as exc:
            why = f"oracle {self.oracle.name} ({self.oracle.model}) could not answer: {exc}"
            if no_hint:
                why += f" (no scene hint: {no_hint})"
            return self._failed(frame, request_id, why, timings), rgb, None
        late = ""
        if deadline_ns and time.time_ns() > deadline_ns:
            late = (f"deadline passed during the prediction ({result.timings_s.get('total', 0.0):.2f} s, "
                    f"{(time.time_ns() - deadline_ns) / 1e9:.2f} s late)")
        grasp = grasp_message(result, frame, request_id=request_id, seq=self._next_seq(), timings_s=timings, error=late)
        return grasp, rgb, result

    def _failed(self, frame: RgbdFrame | None, request_id: str, error: str, timings: dict[str, float],
                camera: str = "") -> Grasp:
        return failed_grasp(camera=camera or frame.camera, frame=frame, request_id=request_id, seq=self._next_seq(),
                            error=error, oracle=self.oracle.name, model=self.oracle.model, timings_s=timings)

    def _fail(self, req: GraspRequest, error: str, timings: dict[str, float]) -> Outcome:
        return self._failed(None, req.request_id, error, timings, camera=req.camera), None, None

    def _publish(self, grasp: Grasp, rgb: np.ndarray | None, result: GraspResult | None) -> None:
        cam = grasp.frame.camera
        key = self.rt.keys.grasp(cam)
        payload = codec.encode(grasp)
        # Counted before the put: a client that has the grasp sees it counted.
        self.served += 1
        self.stopped_early += int(grasp.status == "ok" and grasp.stopped_early)
        with self._latest_lock:
            self._latest[cam] = (key, payload)
        self.rt.put_bytes(key, payload, codec.zenoh_encoding(grasp))
        if grasp.status == "ok":
            self.log.info("reasoner: %s", describe_grasp(grasp))
        else:
            self.log.warning("reasoner: failed grasp %r on %s: %s", grasp.request_id, cam, grasp.error)
        if self.config.overlay and rgb is not None and result is not None:
            try:
                jpeg = overlay_jpeg(rgb, result, quality=self.config.overlay_quality)
            except (cv2.error, RuntimeError, ValueError) as exc:  # the grasp is out; a picture is not worth a crash
                self.log.warning("reasoner: no overlay for grasp %r: %s", grasp.request_id, exc)
                return
            self._put_overlay(cam, jpeg)
            self.outcomes.remember(grasp.request_id, cam, rgb, result)

    def _put_overlay(self, camera: str, jpeg: bytes) -> None:
        self.rt.put_bytes(self.rt.keys.viz_grasp(camera), jpeg, OVERLAY_ENCODING, drop=True)

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

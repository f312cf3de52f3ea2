"""Overlays that learn how their pick ended.

The reasoner draws a grasp's overlay as soon as the grasp is out; the arm
reports the pick much later (``PickResult`` on ``arm/{arm}/result``, with the
object's name). This keeps the last few overlays' inputs by request id and,
when a result names one, draws it again with the object and the outcome and
puts it on ``viz/{camera}/grasp`` once more. Drawing and putting run on a
thread of their own: Zenoh callbacks only enqueue.
"""

from __future__ import annotations

import queue
import threading
from collections import OrderedDict
from typing import Callable

import cv2
import numpy as np

from reasoner_agent.method.result import GraspResult
from reasoner_agent.overlay import PickVerdict, overlay_jpeg
from shared.messages import PickResult
from shared.session import AgentRuntime

KEEP = 8  # overlays waiting for their pick; older ones are forgotten
REASON_CHARS = 70


def verdict_of(result: PickResult) -> PickVerdict:
    """One header line for a pick's outcome: what happened and why."""
    if result.success:
        return PickVerdict(success=True, text=f"SUCCEEDED: lifted {result.lift_height_m * 100:.1f} cm")
    reason = result.reason if len(result.reason) <= REASON_CHARS else result.reason[:REASON_CHARS - 3] + "..."
    return PickVerdict(success=False, text=f"{result.status.upper()}: {reason}" if reason else result.status.upper())


class PickOutcomes:
    """Redraws an overlay with its pick's outcome; ``start()`` after the session is open, ``stop()`` before it closes."""

    def __init__(self, rt: AgentRuntime, *, publish: Callable[[str, bytes], None], quality: int) -> None:
        self.rt, self._publish, self._quality = rt, publish, quality
        self._recent: OrderedDict[str, tuple[str, np.ndarray, GraspResult]] = OrderedDict()
        self._lock = threading.Lock()
        self._results: queue.Queue[PickResult | None] = queue.Queue()
        self._thread: threading.Thread | None = None
        self.redrawn = 0

    def start(self) -> None:
        self.rt.subscribe(self.rt.keys.arm_result("*"), PickResult, lambda _key, r: self._results.put(r))
        self._thread = threading.Thread(target=self._run, name="reasoner-outcomes", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        self._results.put(None)
        if self._thread is not None:
            self._thread.join(timeout_s)

    def remember(self, request_id: str, camera: str, rgb: np.ndarray, result: GraspResult) -> None:
        """Keep what an overlay was drawn from until its pick reports (grasps without a request never do)."""
        if not request_id:
            return
        with self._lock:
            self._recent[request_id] = (camera, rgb, result)
            while len(self._recent) > KEEP:
                self._recent.popitem(last=False)

    def remembered(self) -> int:
        """Overlays still waiting for their pick."""
        with self._lock:
            return len(self._recent)

    def _run(self) -> None:
        while (pick := self._results.get()) is not None:
            with self._lock:
                entry = self._recent.pop(pick.request_id, None)
            if entry is None:
                continue  # another reasoner's grasp, or one long forgotten
            camera, rgb, result = entry
            try:
                jpeg = overlay_jpeg(rgb, result, quality=self._quality, object_name=pick.object_name,
                                    verdict=verdict_of(pick))
            except (cv2.error, RuntimeError, ValueError) as exc:  # a picture is not worth the agent
                self.rt.log.warning("reasoner: no outcome overlay for %r: %s", pick.request_id, exc)
                continue
            self._publish(camera, jpeg)
            self.redrawn += 1

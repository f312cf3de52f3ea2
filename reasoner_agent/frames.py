"""The frames the reasoner can work on: a small ring of the latest frames per camera.

Frames arrive on a Zenoh thread faster than ORACLE-Grasp (seconds per grasp)
consumes them. The store never queues: each camera keeps its ``ring`` most
recent frames and drops the oldest, and at most ``max_cameras`` cameras are
held (the one heard from longest ago goes), so memory is bounded by
cameras × ring × frame size whatever the stream rate or the names sent. The ring (not just the latest frame)
lets a request take "the first frame with stamp >= not_before", the frame
taken right after the arm settled, even when newer ones came in since.
Frames stay encoded here; images are decoded on the worker thread.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

from shared.bounded import BoundedDict
from shared.messages import RgbdFrame

DEFAULT_RING = 4
MAX_RING = 64
MAX_CAMERAS = 16


@dataclass(frozen=True, kw_only=True)
class StoreStats:
    received: int
    held: int
    cameras: tuple[str, ...]


class FrameStore:
    """Thread-safe; ``put`` is quick (a deque append under a lock)."""

    def __init__(self, *, ring: int = DEFAULT_RING, max_cameras: int = MAX_CAMERAS) -> None:
        if not 1 <= ring <= MAX_RING:
            raise ValueError(f"ring {ring}: expected 1..{MAX_RING} frames per camera")
        self._ring = ring
        self._frames: BoundedDict[str, deque[RgbdFrame]] = BoundedDict(max_keys=max_cameras)
        self._cond = threading.Condition()
        self._received = 0

    def put(self, frame: RgbdFrame) -> None:
        with self._cond:
            ring = self._frames.get(frame.camera)
            if ring is None:
                ring = deque(maxlen=self._ring)
            self._frames[frame.camera] = ring  # (re)set: the camera heard from last is kept longest
            ring.append(frame)
            self._received += 1
            self._cond.notify_all()

    def latest(self, camera: str) -> RgbdFrame | None:
        with self._cond:
            ring = self._frames.get(camera)
            return ring[-1] if ring else None

    def cameras(self) -> tuple[str, ...]:
        with self._cond:
            return tuple(self._frames)

    def first_since(self, camera: str, not_before_ns: int, *, timeout_s: float,
                    stop: threading.Event | None = None) -> RgbdFrame | None:
        """The earliest held frame of ``camera`` with ``stamp_ns >= not_before_ns``,
        waiting up to ``timeout_s`` for one to arrive; None if none came (or stop)."""
        def found() -> RgbdFrame | None:
            for frame in self._frames.get(camera, ()):
                if frame.header.stamp_ns >= not_before_ns:
                    return frame
            return None

        with self._cond:
            # New frames wake us through put(); a stop through wake().
            waited = self._cond.wait_for(lambda: found() is not None or (stop is not None and stop.is_set()),
                                         timeout=max(timeout_s, 0.0))
            return found() if waited else None

    def wait_received(self, count: int, *, timeout_s: float) -> bool:
        """Block until ``count`` frames have arrived in all (True) or timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self._received >= count, timeout=timeout_s)

    def wake(self) -> None:
        """Wake every waiter (on stop)."""
        with self._cond:
            self._cond.notify_all()

    def stats(self) -> StoreStats:
        with self._cond:
            held = sum(len(r) for r in self._frames.values())
            return StoreStats(received=self._received, held=held, cameras=tuple(self._frames))

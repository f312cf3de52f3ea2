"""The one bounded cache of the house: a small thread-safe LRU map.

Compiled scenes, fetched SimModels, the geometric oracle's analyses and the
arm's recent requests are all kept in a :class:`Memo`. Concurrent askers of
one key wait for the first one's value instead of computing it again; a
failed computation is forgotten, so the next asker tries again; past
``size`` entries the least recently used goes.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from concurrent.futures import Future
from typing import Generic, TypeVar

T = TypeVar("T")


class Memo(Generic[T]):
    """At most ``size`` values by key, least recently used dropped first."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"memo size {size}: expected at least 1")
        self._size = size
        self._lock = threading.Lock()
        self._items: OrderedDict[Hashable, Future] = OrderedDict()

    def get(self, key: Hashable, compute: Callable[[], T]) -> T:
        """The value of ``key``, computed by ``compute()`` (outside the lock) when not held;
        an exception of ``compute`` reaches every asker of this round and is not kept."""
        with self._lock:
            future = self._items.get(key)
            owner = future is None
            if owner:
                future = self._insert(key, Future())
            else:
                self._items.move_to_end(key)
        if owner:
            try:
                future.set_result(compute())
            except BaseException as exc:
                with self._lock:
                    if self._items.get(key) is future:
                        del self._items[key]
                future.set_exception(exc)
        return future.result()

    def put(self, key: Hashable, value: T) -> None:
        """Hold ``value`` for ``key`` (replacing what was there), as the most recent."""
        future: Future = Future()
        future.set_result(value)
        with self._lock:
            self._items.pop(key, None)
            self._insert(key, future)

    def peek(self, key: Hashable) -> T | None:
        """The computed value of ``key``, or None when it is not held (or not computed yet); no LRU update."""
        with self._lock:
            future = self._items.get(key)
        if future is None or not future.done() or future.exception() is not None:
            return None
        return future.result()

    def values(self) -> list[T]:
        """The computed values, most recently used first."""
        with self._lock:
            futures = list(reversed(self._items.values()))
        return [f.result() for f in futures if f.done() and f.exception() is None]

    def clear(self) -> None:
        with self._lock:
            self._items.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)

    def _insert(self, key: Hashable, future: Future) -> Future:
        # Called with the lock held.
        self._items[key] = future
        while len(self._items) > self._size:
            self._items.popitem(last=False)
        return future

"""A dictionary with a bound on its number of keys, for state held per name off the wire.

Camera, world and key names come from the bus: anyone who can put can invent
new ones (300 frames with new camera names once grew the reasoner by 87 MB,
never released). Per-key rings bound each entry; this bounds the entries:
past ``max_keys`` the key written longest ago goes.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import TypeVar

K = TypeVar("K")
V = TypeVar("V")


class BoundedDict(OrderedDict[K, V]):
    """An OrderedDict that keeps the ``max_keys`` keys most recently set. Not thread-safe: callers lock."""

    def __init__(self, *, max_keys: int) -> None:
        if max_keys < 1:
            raise ValueError(f"max_keys {max_keys}: expected ≥ 1")
        super().__init__()
        self.max_keys = max_keys
        self.evicted = 0

    def __setitem__(self, key: K, value: V) -> None:
        super().__setitem__(key, value)
        self.move_to_end(key)
        while len(self) > self.max_keys:
            self.popitem(last=False)
            self.evicted += 1

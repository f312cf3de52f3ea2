"""A progress line with an ETA, in place on a terminal, one line per step otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, *, total: int, stream: TextIO = sys.stderr, width: int = 24) -> None:
        self.total, self.done = max(total, 1), 0
        self._stream, self._width = stream, width
        self._start = time.monotonic()
        self._tty = stream.isatty()

    def step(self, label: str) -> None:
        self.done += 1
        elapsed = time.monotonic() - self._start
        eta = elapsed / self.done * (self.total - self.done)
        filled = int(self._width * self.done / self.total)
        bar = "#" * filled + "-" * (self._width - filled)
        line = f"[{bar}] {self.done}/{self.total}  {_clock(elapsed)} elapsed, ETA {_clock(eta)}  {label}"
        if self._tty:
            self._stream.write("\r\x1b[K" + line + ("\n" if self.done >= self.total else ""))
        else:
            self._stream.write(line + "\n")
        self._stream.flush()


def _clock(seconds: float) -> str:
    m, s = divmod(int(seconds), 60)
    return f"{m}:{s:02d}"

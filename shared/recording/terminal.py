"""The terminal side of replay: a progress line and space to pause.

Both do nothing special when stderr/stdin are not terminals (a pipe, a
service, a test): progress then prints a plain line every few seconds.
"""

from __future__ import annotations

import os
import select
import sys
import termios
import threading
import time
import tty
from typing import Callable, TextIO

TTY_INTERVAL_S = 0.25
PLAIN_INTERVAL_S = 5.0


class ProgressLine:
    """One status line on ``stream``, redrawn in place on a terminal."""

    def __init__(self, stream: TextIO = sys.stderr, *, enabled: bool = True) -> None:
        self._enabled = enabled  # off with -q: warnings and errors only
        self._stream = stream
        self._tty = stream.isatty()
        self._interval_s = TTY_INTERVAL_S if self._tty else PLAIN_INTERVAL_S
        self._last = float("-inf")
        self._drawn = False

    def update(self, text: str, *, force: bool = False) -> None:
        now = time.monotonic()
        if not self._enabled or (not force and now - self._last < self._interval_s):
            return
        self._last = now
        if self._tty:
            self._stream.write(f"\r{text}\x1b[K")
            self._drawn = True
        else:
            self._stream.write(text + "\n")
        self._stream.flush()

    def close(self) -> None:
        if self._drawn:
            self._stream.write("\n")
            self._stream.flush()


class KeyControl:
    """While active, each key pressed on a terminal stdin calls ``on_key(char)``.

    The terminal is put in cbreak mode (keys arrive unbuffered, Ctrl-C still
    interrupts) and restored on exit, whatever ends the context.
    """

    def __init__(self, on_key: Callable[[str], None], *, stdin: TextIO = sys.stdin) -> None:
        self._on_key = on_key
        self._stdin = stdin
        self._saved: list | None = None
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def active(self) -> bool:
        return self._saved is not None

    @staticmethod
    def available(stdin: TextIO = sys.stdin) -> bool:
        """Whether ``stdin`` is a terminal keys can come from."""
        try:
            return os.isatty(stdin.fileno())
        except (ValueError, OSError, AttributeError):
            return False

    def __enter__(self) -> "KeyControl":
        if self.available(self._stdin):
            fd = self._stdin.fileno()
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
            self._thread = threading.Thread(target=self._read, args=(fd,), name="replay-keys", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._saved is not None:
            termios.tcsetattr(self._stdin.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None

    def _read(self, fd: int) -> None:
        while not self._done.is_set():
            ready, _, _ = select.select([fd], [], [], 0.1)
            if ready:
                char = os.read(fd, 1).decode(errors="replace")
                if not char:
                    return  # stdin closed
                self._on_key(char)

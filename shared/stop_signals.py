"""SIGINT and SIGTERM turned into a ``threading.Event`` being set, safely.

A signal handler runs on the main thread between two bytecodes, possibly while
that thread holds the event's own lock (it is inside ``Event.wait()``, which
takes the lock before it blocks). ``Event.set()`` called straight from the
handler then waits for that lock forever: the process ignores the signal.
The handler therefore hands the work to a short-lived thread and returns.
"""

from __future__ import annotations

import signal
import threading
from typing import Any, Callable

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def set_on_signals(event: threading.Event, *, on_signal: Callable[[signal.Signals], None] | None = None
                   ) -> dict[int, Any]:
    """Install handlers that set ``event`` on SIGINT/SIGTERM (call from the main thread); return the old
    handlers, for :func:`restore_handlers`. ``on_signal`` (e.g. a log line) runs just before the event is
    set, on that same short-lived thread."""
    def stop(sig: signal.Signals) -> None:
        if on_signal is not None:
            on_signal(sig)
        event.set()

    def handler(signum: int, _frame: Any) -> None:
        threading.Thread(target=stop, args=(signal.Signals(signum),), name="stop-signal", daemon=True).start()

    return {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}


def restore_handlers(old: dict[int, Any]) -> None:
    for sig, handler in old.items():
        signal.signal(sig, handler)

"""A subscriber in its own process, for tests to freeze (SIGSTOP) like a hung reader.

    python -m tests.helpers.frozen_subscriber ENDPOINT KEY

Connects as a peer to ENDPOINT, subscribes to KEY, prints ``ready`` once the
first sample has arrived, then waits until its stdin closes.
"""

from __future__ import annotations

import sys
import threading

from shared.session import ZenohSettings, open_session


def main(argv: list[str]) -> int:
    endpoint, key = argv
    got = threading.Event()
    session = open_session(ZenohSettings(mode="peer", connect=(endpoint,)))
    try:
        session.declare_subscriber(key, lambda _sample: got.set())
        if not got.wait(30):
            print(f"no sample on {key} within 30 s", flush=True)
            return 1
        print("ready", flush=True)
        sys.stdin.read()
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

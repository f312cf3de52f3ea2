"""A stop signal that lands while the main thread holds the stop event's lock still stops the process."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from tests.helpers.processes import REPO, agent_env

# Event.wait() holds the event's lock for a moment before it blocks; a signal landing then used to
# deadlock a handler that called Event.set() itself (an agent ignored SIGINT, rarely). Holding the
# lock while the signal is delivered makes that moment certain instead of rare.
HOLD_LOCK_AND_SIGNAL = """
    with stop._cond:
        os.kill(os.getpid(), signal.{sig})
        for _ in range(1000):  # bytecodes: the handler runs between two of them
            pass
    print("stopped" if stop.wait(10) else "not stopped", flush=True)
"""
BARE_EVENT = """
    import os, signal, threading
    from shared.stop_signals import set_on_signals, restore_handlers
    stop = threading.Event()
    seen = []
    old = set_on_signals(stop, on_signal=seen.append)
""" + HOLD_LOCK_AND_SIGNAL + """
    restore_handlers(old)
    assert signal.getsignal(signal.SIGINT) is old[signal.SIGINT]
    print(seen[0].name)
"""
AGENT_RUNTIME = """
    import os, signal
    from shared.session import AgentRuntime, ZenohSettings
    with AgentRuntime(role="testpeer", settings=ZenohSettings(mode="client", connect=["{endpoint}"])) as rt:
        stop = rt.stop
""" + textwrap.indent(HOLD_LOCK_AND_SIGNAL, "    ")


def run_script(script: str, **fields: str) -> list[str]:
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(script).format(**fields)], cwd=REPO,
                          env=agent_env(), capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_a_signal_landing_while_the_event_lock_is_held_still_sets_it():
    assert run_script(BARE_EVENT, sig="SIGINT") == ["stopped", "SIGINT"]
    assert run_script(BARE_EVENT, sig="SIGTERM") == ["stopped", "SIGTERM"]


def test_an_agent_runtime_stops_on_a_signal_landing_while_its_stop_lock_is_held(zenoh_router):
    assert run_script(AGENT_RUNTIME, sig="SIGINT", endpoint=zenoh_router.endpoint) == ["stopped"]

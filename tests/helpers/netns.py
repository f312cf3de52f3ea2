"""Network namespaces for tests across hosts: whether they can be made here, and the processes started in
them (each one's output in a log file, stopped on exit)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from tests.helpers.processes import REPO, agent_env, stop_process


def sh(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, timeout=30)


def must(*args: str) -> None:
    done = sh(*args)
    assert done.returncode == 0, f"{' '.join(args)}: {done.stderr}"


def netns_unavailable(tag: str) -> str:
    """Why network namespaces cannot be made here ("" when they can)."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return "needs root and iproute2"
    probe = f"{tag}probe"
    made = sh("ip", "netns", "add", probe)
    sh("ip", "netns", "del", probe)
    return "" if made.returncode == 0 else f"cannot make a network namespace: {made.stderr.strip()}"


class Hosts:
    """Processes started in the namespaces (``ns``: host name -> namespace), stopped on exit."""

    def __init__(self, ns: dict[str, str], logs: Path) -> None:
        self.ns, self.logs, self.procs = ns, logs, []

    def start(self, host: str, name: str, *argv: str) -> subprocess.Popen:
        """``oracle-grasp ARGV…`` in ``host``'s namespace, its output in ``LOGS/NAME.log``."""
        log = open(self.logs / f"{name}.log", "a")
        proc = subprocess.Popen(["ip", "netns", "exec", self.ns[host], sys.executable, "-m", "shared.cli", *argv],
                                cwd=REPO, env=agent_env(), stdout=log, stderr=subprocess.STDOUT)
        log.close()
        self.procs.append((name, proc))
        return proc

    def run(self, host: str, *argv: str, timeout: float = 240) -> subprocess.CompletedProcess:
        return subprocess.run(["ip", "netns", "exec", self.ns[host], *argv], cwd=REPO, env=agent_env(),
                              capture_output=True, text=True, timeout=timeout)

    def check(self) -> None:
        for name, proc in self.procs:
            assert proc.poll() is None, f"{name} exited: {self.log(name)[-2000:]}"

    def kill(self, name: str) -> None:
        """SIGKILL process ``name`` (a crash: no goodbye) and forget it."""
        for entry in [e for e in self.procs if e[0] == name]:
            entry[1].kill()
            entry[1].wait(10)
            self.procs.remove(entry)

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")

    def wait_line(self, name: str, text: str, *, timeout_s: float, since: int = 0) -> int:
        """Wait until ``name``'s log has a line holding ``text`` past offset ``since``; the offset after it."""
        deadline = time.monotonic() + timeout_s
        while True:
            log = self.log(name)
            at = log.find(text, since)
            if at >= 0:
                return log.find("\n", at) + 1 or len(log)
            assert time.monotonic() < deadline, f"{name} never logged {text!r}: {log[-2000:]}"
            time.sleep(0.02)  # polling the log for the line, bounded by the deadline

    def stop(self) -> None:
        for _name, proc in reversed(self.procs):
            stop_process(proc, timeout_s=10)

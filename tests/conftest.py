"""Fixtures shared by the test suite: a real Zenoh router on loopback and
sessions connected to it (FIELD-NOTES: scouting off, explicit endpoints)."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from shared.cell.launcher import free_port
from shared.session import ZenohSettings, open_session

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass
class RouterProcess:
    proc: subprocess.Popen
    endpoint: str

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def start_router(port: int | None = None) -> RouterProcess:
    """Start ``oracle-grasp router`` on a free loopback port; returns once it is ready."""
    endpoint = f"tcp/127.0.0.1:{port or free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "shared.cli", "router", "--listen", endpoint],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=REPO,
    )
    line = proc.stdout.readline()  # blocks until "router ready" (or EOF if it died)
    if not line.startswith("router ready"):
        proc.kill()
        raise RuntimeError(f"router did not start: {line!r}")
    return RouterProcess(proc=proc, endpoint=endpoint)


@pytest.fixture
def zenoh_router():
    router = start_router()
    yield router
    router.stop()


@pytest.fixture
def client_settings(zenoh_router) -> ZenohSettings:
    return ZenohSettings(mode="client", connect=(zenoh_router.endpoint,))


@pytest.fixture
def client_session(client_settings):
    session = open_session(client_settings)
    yield session
    session.close()


def agent_env() -> dict[str, str]:
    """Environment for agent subprocesses: the repo importable, CPU rendering."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("MUJOCO_GL", "egl")
    return env

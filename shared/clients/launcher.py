"""Start the cell's agents as processes on this machine, watch them, stop them.

Each agent runs as ``python -m shared.cli <agent> ...`` in its own process
group (so Ctrl-C reaches only the orchestrator, which then stops the agents
in order, the recorder last), with its log in ``logs/<name>.log``.

Motion is signed here as on a deployed cell: the cell makes an operator and a
reasoner key for this run only (in a private temporary folder, removed when
the cell stops), the arm trusts just those, the reasoner signs with its own,
and :attr:`ProcessGroup.signer` signs the orchestrator's commands.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from shared.errors import OracleGraspError
from shared.keys import Keys
from shared.session import ZenohSettings, open_session
from shared.signing import Signer, load_signer, make_key_pair

log = logging.getLogger("oracle.cell")
STOP_TIMEOUT_S = 5.0


class AgentDied(OracleGraspError):
    """An agent process exited while the cell was running."""


@dataclass(frozen=True, kw_only=True)
class AgentSpec:
    """One agent process: its sub-command and arguments, and the liveliness
    role that says it is up (``oracle/alive/{role}/*``)."""

    name: str
    argv: list[str]
    role: str
    ident: str = "*"  # its id in oracle/alive/{role}/{ident}, when several agents share a role
    stop_order: int = 0  # lower stops first; the recorder stops last


def interrupt_on_sigterm() -> None:
    """Treat SIGTERM like Ctrl-C, so the agents are stopped on the way out either way."""
    def handler(signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class _Running:
    spec: AgentSpec
    proc: subprocess.Popen
    log_path: Path


@dataclass
class ProcessGroup:
    """The cell's processes on this machine: a router plus agents on loopback.
    Use as a context manager."""

    specs: list[AgentSpec]
    log_dir: Path
    prefix: str = "oracle"
    start_timeout_s: float = 60.0
    endpoint: str = field(default_factory=lambda: f"tcp/127.0.0.1:{free_port()}")
    _running: list[_Running] = field(default_factory=list)
    signer: Signer | None = None  # the operator's key of this run, set on enter
    _keys_dir: Path | None = None

    @property
    def settings(self) -> ZenohSettings:
        return ZenohSettings(mode="client", connect=(self.endpoint,), prefix=self.prefix)

    def __enter__(self) -> "ProcessGroup":
        self.log_dir.mkdir(parents=True, exist_ok=True)
        try:
            self._make_keys()
            self._spawn(AgentSpec(name="router", argv=["router", "--listen", self.endpoint, "--prefix", self.prefix],
                                  role="router", stop_order=100))
            self._wait_alive(self._running[:1])
            for spec in self.specs:
                self._spawn(spec)
            self._wait_alive(self._running[1:])
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def check(self) -> None:
        """Raise AgentDied, with the end of its log, if any agent has exited."""
        for run in self._running:
            rc = run.proc.poll()
            if rc is not None:
                raise AgentDied(f"{run.spec.name} exited with code {rc}; last log lines:\n{_tail(run.log_path)}")

    def pids(self) -> dict[str, int]:
        """The process id of each agent, by name (the router included)."""
        return {run.spec.name: run.proc.pid for run in self._running}

    def stop(self) -> None:
        """SIGTERM every agent (in stop order), then kill what is still there."""
        for run in sorted(self._running, key=lambda r: r.spec.stop_order):
            if run.proc.poll() is None:
                run.proc.send_signal(signal.SIGTERM)
                try:
                    run.proc.wait(STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    log.warning("%s did not stop in %.0f s; killing it", run.spec.name, STOP_TIMEOUT_S)
                    run.proc.kill()
                    run.proc.wait()
        self._running.clear()
        if self._keys_dir is not None:
            shutil.rmtree(self._keys_dir, ignore_errors=True)
            self._keys_dir = None

    # ------------------------------------------------------------------ internals

    def _make_keys(self) -> None:
        self._keys_dir = Path(tempfile.mkdtemp(prefix="oracle-grasp-keys-"))  # 0700, this user only
        for name in ("operator", "reasoner"):
            make_key_pair(name, self._keys_dir)
        self.signer = load_signer(self._keys_dir / "operator.key")

    def _key_flags(self, role: str) -> list[str]:
        if self._keys_dir is None:
            return []
        if role == "arm":
            return ["--command-key", str(self._keys_dir / "operator.pub"),
                    "--grasp-key", str(self._keys_dir / "reasoner.pub")]
        if role == "reasoner":
            return ["--signing-key", str(self._keys_dir / "reasoner.key")]
        return []

    def _spawn(self, spec: AgentSpec) -> None:
        argv = list(spec.argv)
        if spec.name != "router":
            argv[1:1] = ["--mode", "client", "--connect", self.endpoint, "--prefix", self.prefix,
                         *self._key_flags(spec.role)]
        log_path = self.log_dir / f"{spec.name}.log"
        env = dict(os.environ)
        env.setdefault("MUJOCO_GL", "egl")
        env["PYTHONUNBUFFERED"] = "1"
        with open(log_path, "w") as out:
            proc = subprocess.Popen([sys.executable, "-m", "shared.cli", *argv], stdout=out, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env=env, start_new_session=True)
        log.info("started %s (pid %d): oracle-grasp %s", spec.name, proc.pid, " ".join(argv))
        self._running.append(_Running(spec, proc, log_path))

    def _wait_alive(self, runs: list[_Running]) -> None:
        keys = Keys(self.prefix)
        deadline = time.monotonic() + self.start_timeout_s
        with open_session(self.settings, stop=threading.Event()) as s:
            for run in runs:
                while not _alive(s, keys, run.spec.role, run.spec.ident):
                    self.check()
                    if time.monotonic() > deadline:
                        raise AgentDied(f"{run.spec.name} not up after {self.start_timeout_s:.0f} s; "
                                        f"last log lines:\n{_tail(run.log_path)}")
                    time.sleep(0.1)  # polling a process's start-up; nothing to wait on
                log.info("%s is up", run.spec.name)


def _alive(session: zenoh.Session, keys: Keys, role: str, ident: str = "*") -> bool:
    return any(r.ok is not None for r in session.liveliness().get(keys.alive(role, ident), timeout=1.0))


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"

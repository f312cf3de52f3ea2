"""The arm agent: owns the simulated cell and talks to the bus.

Threads: Zenoh callbacks only decode and enqueue (commands, grasps) or reply
from a cached payload (the model query); one sim thread steps MuJoCo, runs
the commands one at a time and publishes SimState (``sim_rate_hz``) always and
ArmState (``arm_rate_hz`` while moving, ``idle_arm_rate_hz`` otherwise), each
on a fixed wall-clock schedule with catch-up (:class:`arm_agent.rate.RateTimer`),
so a late tick or a short stall under load does not lower the rate. A
``stop`` command halts motion at once from the callback thread through
:class:`Halt`; commands received before a stop are dropped, those after it run.

Keys (see ``shared.keys``): in ``arm/{arm}/command``, ``grasp/{camera}``, ``pool/claim/*`` and the
tokens ``pool/member/*`` (to ask again when the serving reasoner goes);
out ``arm/{arm}/state|trajectory|result``, ``request/{camera}``,
``sim/{world}/state``; queryable ``sim/{world}/model``.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass, field

import zenoh

from arm_agent.cycle import PickCycle
from arm_agent.rate import RateTimer
from arm_agent.workcell import Workcell, WorkcellConfig
from shared import codec
from shared.errors import ConfigError
from shared.messages import ArmCommand, Grasp

_FORBIDDEN_IN_NAMES = set("/*$?# ")
from shared.requester import RequestWatch
from shared.session import AgentRuntime


@dataclass(frozen=True, kw_only=True)
class ArmConfig:
    world: str = "cell"
    arm: str = "panda"
    workcell: WorkcellConfig = field(default_factory=WorkcellConfig)
    grasp_timeout_s: float = 60.0
    camera_prefix: str = ""  # the scene's cameras are PREFIX + name on the bus (several cells on one bus)
    sim_rate_hz: float = 40.0
    arm_rate_hz: float = 60.0
    idle_arm_rate_hz: float = 10.0

    def __post_init__(self) -> None:
        if self.camera_prefix and _FORBIDDEN_IN_NAMES & set(self.camera_prefix):
            raise ConfigError(f"--camera-prefix {self.camera_prefix!r}: expected a name without '/', '*', '$', "
                              "'?', '#' or spaces")
        if self.grasp_timeout_s <= 0:
            raise ConfigError(f"--grasp-timeout-s: expected a positive number of seconds, got {self.grasp_timeout_s}")
        if min(self.sim_rate_hz, self.arm_rate_hz, self.idle_arm_rate_hz) <= 0:
            raise ConfigError(f"sim_rate_hz, arm_rate_hz, idle_arm_rate_hz: expected positive rates, got "
                              f"{self.sim_rate_hz}, {self.arm_rate_hz}, {self.idle_arm_rate_hz}")

    def scene_camera(self, camera: str) -> str:
        """The scene's camera of a camera named in a command (its bus name, or the scene's name itself)."""
        prefix = self.camera_prefix
        return camera[len(prefix):] if prefix and camera.startswith(prefix) else camera

    def bus_camera(self, camera: str) -> str:
        """The bus name (in keys and requests) of a camera named in a command."""
        return self.camera_prefix + self.scene_camera(camera)


def describe_command(cmd: ArmCommand) -> str:
    """One log phrase for a command: its name, what it names, its id."""
    parts = []
    if cmd.command in ("reset", "auto"):
        parts.append(f"object {cmd.object_name or '(drawn)'}")
        parts.append(f"seed {cmd.seed if cmd.seed >= 0 else '(next)'}")
    if cmd.command == "auto":
        parts.append(f"count {cmd.count}")
    if cmd.request_id:
        parts.append(f"id {cmd.request_id}")
    return f"{cmd.command} ({', '.join(parts)})" if parts else cmd.command


class Halt:
    """A stop that reaches the sim thread from any thread, in order with commands.

    Each command is stamped with the stop count when it arrives; it is
    halted (``is_set``) as soon as a later stop comes, or the agent stops.
    """

    def __init__(self, shutdown: threading.Event) -> None:
        self._count = 0
        self._lock = threading.Lock()
        self._shutdown = shutdown

    def trigger(self) -> None:
        with self._lock:
            self._count += 1

    def stamp(self) -> int:
        with self._lock:
            return self._count

    def token(self, stamp: int) -> "HaltToken":
        return HaltToken(self, stamp)

    def superseded(self, stamp: int) -> bool:
        with self._lock:
            return self._count != stamp or self._shutdown.is_set()


class HaltToken:
    """``is_set()`` like a threading.Event: True once a stop came after the stamp."""

    def __init__(self, halt: Halt, stamp: int) -> None:
        self._halt, self._stamp = halt, stamp

    def is_set(self) -> bool:
        return self._halt.superseded(self._stamp)


class ArmAgent:
    """Run with ``agent.run()`` (blocks until ``rt.stop``) or ``start()``/``close()``."""

    def __init__(self, rt: AgentRuntime, config: ArmConfig | None = None, *, workcell: Workcell | None = None) -> None:
        self.rt = rt
        self.config = config or ArmConfig()
        self.keys = rt.keys
        self.workcell = workcell or Workcell(self.config.workcell)
        self.halt = Halt(rt.stop)
        self.commands: queue.Queue[tuple[ArmCommand, int]] = queue.Queue()
        self.grasps: queue.Queue[tuple[int, Grasp]] = queue.Queue()
        self._model_reply = self._encode_model()
        self._thread: threading.Thread | None = None
        self._seq = {"sim": 0, "arm": 0}
        self._timers = {"sim": RateTimer(self.config.sim_rate_hz), "arm": RateTimer(self.config.idle_arm_rate_hz)}
        self.watch: RequestWatch | None = None  # declared by start()
        self.cycle = PickCycle(self)
        self.last_command_id = ""

    # ---------------------------------------------------------------- lifecycle

    def start(self) -> None:
        rt, cfg = self.rt, self.config
        rt.subscribe(self.keys.arm_command(cfg.arm), ArmCommand, self._on_command)
        if cfg.camera_prefix:  # one cell of several on the bus: only its own cameras' grasps
            model = self.cell.world.model
            for name in (model.camera(i).name for i in range(model.ncam)):
                rt.subscribe(self.keys.grasp(cfg.bus_camera(name)), Grasp, self._on_grasp)
        else:
            rt.subscribe(self.keys.grasp("*"), Grasp, self._on_grasp)
        self.watch = RequestWatch(rt)
        rt.declare(rt.session.declare_queryable(self.keys.sim_model(cfg.world), self._on_model_query, complete=False))
        self._put_model()
        self._thread = threading.Thread(target=self._loop, name="arm-sim", daemon=True)
        self._thread.start()
        rt.log.info("arm %s ready in world %s: object %s, model %s", cfg.arm, cfg.world,
                    self.workcell.object_name, self.workcell.model_id)

    def run(self) -> None:
        self.start()
        try:
            self.rt.wait()
        finally:
            self.close()

    def close(self) -> None:
        self.rt.stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
            self._thread = None

    # ---------------------------------------------------------------- Zenoh callbacks (quick)

    def _on_command(self, _key: str, cmd: ArmCommand) -> None:
        if cmd.command == "stop":
            self.halt.trigger()
        self.commands.put((cmd, self.halt.stamp()))

    def _on_grasp(self, _key: str, grasp: Grasp) -> None:
        self.grasps.put((time.time_ns(), grasp))

    def _put_model(self) -> None:
        """Also put each new model (before the states that name it): queries
        are not recorded, samples are, so a recording holds every scene's
        model and a replay can answer for it (``replay --serve``)."""
        self.rt.put_bytes(self.keys.sim_model(self.config.world), *self._model_reply)

    def _on_model_query(self, query: zenoh.Query) -> None:
        payload, encoding = self._model_reply
        query.reply(self.keys.sim_model(self.config.world), payload, encoding=encoding)

    # ---------------------------------------------------------------- sim thread

    def _loop(self) -> None:
        try:
            self.publish_state("idle", force=True)
            while not self.rt.stop.is_set():
                try:
                    cmd, stamp = self.commands.get_nowait()
                except queue.Empty:
                    self.idle_tick("idle")
                    self.cycle.drain_stray_grasps()
                    continue
                self._run_command(cmd, stamp)
        except Exception:  # noqa: BLE001 - the sim thread logs and ends the agent instead of dying silently
            self.rt.log.exception("the sim loop failed; stopping the arm agent")
            self.rt.stop.set()

    def _run_command(self, cmd: ArmCommand, stamp: int) -> None:
        halted = self.halt.token(stamp)
        log = self.rt.log
        if cmd.command == "stop":
            self.workcell.sim.hold_here()
            log.info("stop: holding at the current pose")
            self._finish(cmd, "stopped")
            return
        if halted.is_set():
            log.info("%s dropped: a stop came after it", describe_command(cmd))
            if cmd.command in ("pick", "auto"):
                self.cycle.publish_stopped(cmd.request_id, "a stop came before the pick started")
            self._finish(cmd, "stopped")
            return
        log.info("command %s", describe_command(cmd))
        try:
            mode = self._dispatch(cmd, halted)
        except (ConfigError, KeyError) as exc:
            # A bad command (an unknown object, a scene that cannot be placed) is
            # reported and the cell stays as it was; the agent goes on.
            reason = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            log.error("command %s failed: %s", cmd.command, reason)
            if cmd.command in ("pick", "auto"):
                self.cycle.publish_error(cmd.request_id, reason)
            mode = "error"
        self._finish(cmd, mode)

    def _dispatch(self, cmd: ArmCommand, halted: "HaltToken") -> str:
        """Run one command; the mode the arm is left in."""
        if cmd.command == "home":
            if not self.cycle.go_observe(halted, mode="moving", camera=self.config.scene_camera(cmd.camera)):
                return "stopped"
            self.rt.log.info("home: at the %s observe pose", cmd.camera)
        elif cmd.command == "reset":
            self.reset(seed=cmd.seed, object_name=cmd.object_name)
        elif cmd.command == "pick":
            self.cycle.pick(cmd, halted)
        elif cmd.command == "auto":
            self.cycle.auto(cmd, halted)
        return "stopped" if halted.is_set() else "idle"

    def _finish(self, cmd: ArmCommand, mode: str) -> None:
        """Say the command is done: an ArmState naming it, at once."""
        self.last_command_id = cmd.request_id
        self.publish_state(mode, force=True)

    def reset(self, *, seed: int, object_name: str) -> None:
        self.workcell.reset(seed=None if seed < 0 else seed, object_name=object_name)
        self._model_reply = self._encode_model()
        self._put_model()
        self.rt.log.info("new scene: %s (seed %d, model %s)", self.workcell.object_name, self.workcell.seed, self.workcell.model_id)
        self.publish_state("idle", force=True)

    def idle_tick(self, mode: str) -> None:
        """Hold still for one control tick at real time, publishing what is due."""
        self.workcell.idle_step()
        self.publish_state(mode)

    def publish_state(self, mode: str, *, force: bool = False) -> None:
        """Put SimState and ArmState when their schedules are due (both at once when ``force``)."""
        now = time.perf_counter()
        cfg = self.config
        timers = self._timers
        timers["arm"].rate_hz = cfg.arm_rate_hz if mode in ("moving", "picking") else cfg.idle_arm_rate_hz
        if timers["sim"].due(now) or force:
            self._seq["sim"] += 1
            self.rt.put(self.keys.sim_state(cfg.world), self.workcell.sim_state(cfg.world, seq=self._seq["sim"]), drop=True)
        if timers["arm"].due(now) or force:
            self._seq["arm"] += 1
            self.rt.put(self.keys.arm_state(cfg.arm), self.workcell.arm_state(cfg.arm, mode=mode, seq=self._seq["arm"],
                                                                         last_command_id=self.last_command_id),
                        drop=True)

    def _encode_model(self) -> tuple[bytes, str]:
        """The current scene's SimModel, encoded once per scene: queries and puts reuse it."""
        model = self.workcell.sim_model(self.config.world)
        return codec.encode(model), codec.zenoh_encoding(model)


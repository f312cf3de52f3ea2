"""The pick cycle on the sim thread: observe, request, wait, check, plan, run, report.

1. The arm goes to its observe pose and settles; ``not_before`` is the sim
   time then, and SimState is published at once so a frame of the settled
   scene can be rendered.
2. A ``GraspRequest`` goes to ``request/{camera}`` with a deadline
   (``grasp_timeout_s`` on the wall clock). While waiting, the request is
   asked again (same id and deadline, the next attempt) when the reasoner
   serving it leaves the pool (:class:`shared.requester.RequestWatch`).
3. Grasps are drained from the agent's queue while the sim idles: the one
   with the request's id is checked (:func:`arm_agent.safety.vet`) and
   planned; others are refused with a result of their own (another request,
   or an expired one: its deadline) and the wait goes on; grasps without a
   request id (a reasoner running free) are only counted.
4. No grasp by the deadline: a ``timeout`` result, the arm stays where it is.
5. The trajectory is published, then run; the ``PickResult`` says whether the
   object was lifted ≥ ``success_lift_m`` and held ``hold_s`` (8 cm and 2 s by
   default, :class:`arm_agent.pick_plan.PickConfig`).
"""

from __future__ import annotations

import queue
import time
import uuid
from collections import OrderedDict
from dataclasses import replace
from typing import TYPE_CHECKING

from arm_agent.safety import Expectation, GraspRefused, vet
from shared.messages import ArmCommand, Grasp, GraspRequest, Header, PickResult

if TYPE_CHECKING:
    from arm_agent.agent import ArmAgent, HaltToken

_RECENT_REQUESTS = 64  # expectations kept so that a late grasp is refused for its deadline


class PickCycle:
    def __init__(self, agent: "ArmAgent") -> None:
        self.agent = agent
        self.recent: OrderedDict[str, Expectation] = OrderedDict()
        self.free_running_grasps = 0
        self._result_seq = 0
        self._traj_seq = 0

    # ---------------------------------------------------------------- commands

    def go_observe(self, halted: "HaltToken", *, mode: str, camera: str = "overhead") -> bool:
        """Move to the observe pose of ``camera`` (if not there); False when stopped."""
        workcell = self.agent.workcell
        if not workcell.at_observe(camera):
            plan = workcell.plan_observe(camera)
            self.publish_trajectory(plan, request_id="")
            run = workcell.run(plan, stop=halted, on_tick=lambda _seg: self.agent.publish_state(mode))
            if not run.completed:
                self.agent.publish_state("stopped", force=True)
                return False
        self.agent.publish_state("idle", force=True)
        return True

    def auto(self, cmd: ArmCommand, halted: "HaltToken") -> None:
        base = cmd.request_id or _new_id()
        for i in range(max(1, cmd.count)):
            if halted.is_set():
                break
            self.agent.reset(seed=cmd.seed + i if cmd.seed >= 0 else -1, object_name=cmd.object_name)
            self.pick(replace(cmd, request_id=f"{base}-{i + 1}"), halted)

    def pick(self, cmd: ArmCommand, halted: "HaltToken") -> PickResult:
        agent, workcell = self.agent, self.agent.workcell
        request_id = cmd.request_id or _new_id()
        started = time.perf_counter()
        scene_camera, camera = agent.config.scene_camera(cmd.camera), agent.config.bus_camera(cmd.camera)
        if not self.go_observe(halted, mode="moving", camera=scene_camera):
            return self.publish_stopped(request_id, "stopped on the way to the observe pose")
        expect = Expectation(request_id=request_id, not_before_ns=workcell.sim.time_ns,
                             deadline_wall_ns=time.time_ns() + int(agent.config.grasp_timeout_s * 1e9))
        self._remember(expect)
        agent.publish_state("picking", force=True)
        request = GraspRequest(
            header=Header.now(stamp_ns=workcell.sim.time_ns), request_id=request_id, camera=camera,
            not_before_ns=expect.not_before_ns, deadline_wall_ns=expect.deadline_wall_ns, options=cmd.options)
        agent.watch.begin(request)
        agent.rt.put(agent.keys.request(camera), request)
        agent.rt.log.info("pick %s: asked %s for a grasp (not before %d ns)", request_id, camera,
                          expect.not_before_ns)
        asked = time.perf_counter()
        try:
            got = self._await(expect, halted)
        finally:
            agent.watch.end()
        timings = {"observe": asked - started, "wait_grasp": time.perf_counter() - asked}
        if got is None:
            if halted.is_set():
                return self.publish_stopped(request_id, "stopped while waiting for a grasp")
            return self._publish(request_id, "timeout", f"no grasp for request {request_id} within "
                                 f"{agent.config.grasp_timeout_s:g} s; the arm stays where it is", timings=timings)
        arrived, grasp = got
        return self._execute(grasp, expect, arrived, halted, camera=scene_camera, timings=timings, started=started)

    def publish_stopped(self, request_id: str, reason: str) -> PickResult:
        self.agent.publish_state("stopped", force=True)
        return self._publish(request_id, "stopped", reason)

    def publish_error(self, request_id: str, reason: str) -> PickResult:
        self.agent.publish_state("error", force=True)
        return self._publish(request_id, "error", reason)

    def drain_stray_grasps(self) -> None:
        """Between picks: every grasp that arrives is refused or counted."""
        while True:
            try:
                arrived, grasp = self.agent.grasps.get_nowait()
            except queue.Empty:
                return
            self._stray(grasp, arrived, waiting_for="")

    # ---------------------------------------------------------------- steps

    def _await(self, expect: Expectation, halted: "HaltToken") -> tuple[int, Grasp] | None:
        agent = self.agent
        while not halted.is_set() and time.time_ns() < expect.deadline_wall_ns:
            agent.idle_tick("picking")
            self._ask_again_if_due()
            while not agent.grasps.empty():
                arrived, grasp = agent.grasps.get_nowait()
                if grasp.request_id == expect.request_id:
                    return arrived, grasp
                self._stray(grasp, arrived, waiting_for=expect.request_id)
        return None

    def _ask_again_if_due(self) -> None:
        due = self.agent.watch.due()
        if due is not None:
            request, why = due
            self.agent.rt.log.warning("pick %s: asking again (attempt %d): %s", request.request_id, request.attempt, why)
            self.agent.rt.put(self.agent.keys.request(request.camera), request)

    def _execute(self, grasp: Grasp, expect: Expectation, arrived: int, halted: "HaltToken", *, camera: str,
                 timings: dict[str, float], started: float) -> PickResult:
        agent, workcell = self.agent, self.agent.workcell
        rid = expect.request_id
        try:
            point = vet(grasp, expect=expect, workspace=workcell.workspace, arrived_wall_ns=arrived)
            pick = workcell.plan_pick(point, camera=camera)
        except GraspRefused as refusal:
            agent.rt.log.warning("pick %s refused: %s", rid, refusal)
            agent.publish_state("idle", force=True)
            return self._publish(rid, "refused", str(refusal), timings=timings)
        self.publish_trajectory(pick.plan, request_id=rid)
        outcome = workcell.run_pick(pick, stop=halted, on_tick=lambda _seg: agent.publish_state("picking"))
        timings = {**timings, **outcome.timings_s, "total": time.perf_counter() - started}
        if not outcome.completed:
            agent.publish_state("stopped", force=True)
            return self._publish(rid, "stopped", "stopped during the pick", timings=timings,
                                 lift=outcome.lift_height_m, p_world=point.p_world)
        agent.publish_state("idle", force=True)
        status = "succeeded" if outcome.success else "failed"
        agent.rt.log.info("pick %s %s: %s", rid, status, outcome.reason)
        return self._publish(rid, status, outcome.reason, success=outcome.success, timings=timings,
                             lift=outcome.lift_height_m, p_world=point.p_world)

    def _stray(self, grasp: Grasp, arrived: int, *, waiting_for: str) -> None:
        if not grasp.request_id:
            self.free_running_grasps += 1
            return
        known = self.recent.get(grasp.request_id)
        if known is not None:
            try:  # an answer to an earlier request: most likely late (its deadline)
                vet(grasp, expect=known, workspace=self.agent.workcell.workspace, arrived_wall_ns=arrived)
                refusal = GraspRefused("request", "the arm is no longer waiting for this request")
            except GraspRefused as exc:
                refusal = exc
        else:
            wanted = f"request {waiting_for!r}" if waiting_for else "no request"
            refusal = GraspRefused("request", f"the grasp answers request {grasp.request_id!r}, "
                                              f"which the arm did not make; it is waiting for {wanted}")
        self.agent.rt.log.warning("grasp for %s refused: %s", grasp.request_id, refusal)
        self._publish(grasp.request_id, "refused", str(refusal))

    # ---------------------------------------------------------------- publishing

    def publish_trajectory(self, plan, *, request_id: str) -> None:
        agent = self.agent
        self._traj_seq += 1
        msg = plan.to_message(arm=agent.config.arm, request_id=request_id, stamp_ns=agent.workcell.sim.time_ns,
                              seq=self._traj_seq)
        agent.rt.put(agent.keys.arm_trajectory(agent.config.arm), msg)

    def _publish(self, request_id: str, status: str, reason: str, *, success: bool = False,
                 timings: dict[str, float] | None = None, lift: float = 0.0, p_world=(0.0, 0.0, 0.0)) -> PickResult:
        agent = self.agent
        self._result_seq += 1
        result = PickResult(
            header=Header.now(seq=self._result_seq, stamp_ns=agent.workcell.sim.time_ns), arm=agent.config.arm,
            request_id=request_id, status=status, success=success, reason=reason,
            object_name=agent.workcell.object_name, lift_height_m=float(lift),
            p_world=tuple(float(v) for v in p_world), timings_s=dict(timings or {}),
        )
        agent.rt.put(agent.keys.arm_result(agent.config.arm), result)
        return result

    def _remember(self, expect: Expectation) -> None:
        self.recent[expect.request_id] = expect
        while len(self.recent) > _RECENT_REQUESTS:
            self.recent.popitem(last=False)


def _new_id() -> str:
    return uuid.uuid4().hex[:12]

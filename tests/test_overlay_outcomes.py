"""A grasp's overlay is drawn again with its pick's outcome once the arm reports it (real Zenoh on loopback)."""

from __future__ import annotations

import queue

import cv2
import numpy as np

from reasoner_agent.method.pipeline import predict_grasp
from reasoner_agent.oracles.fakes.scripted import ScriptedOracle
from reasoner_agent.overlay import SUCCESS_RGB, header_lines
from reasoner_agent.overlay_outcomes import PickOutcomes, verdict_of
from shared.messages import GraspOptions, Header, PickResult
from shared.session import AgentRuntime

RGB = np.full((480, 640, 3), 100, np.uint8)


def test_verdicts_say_what_happened_and_why():
    ok = PickResult(header=Header(), arm="panda", status="succeeded", success=True, lift_height_m=0.148)
    assert verdict_of(ok).success and verdict_of(ok).text == "SUCCEEDED: lifted 14.8 cm"
    refused = PickResult(header=Header(), arm="panda", status="refused", reason="workspace: " + "x" * 200)
    v = verdict_of(refused)
    assert not v.success and v.text.startswith("REFUSED: workspace: ") and len(v.text) < 90


def test_the_outcome_overlay_follows_the_pick_result(client_settings):
    result = predict_grasp(RGB, oracle=ScriptedOracle.aiming_at([(320.0, 240.0)]), options=GraspOptions())
    drawn: queue.Queue[tuple[str, bytes]] = queue.Queue()
    with AgentRuntime(role="reasoner", ident="t", settings=client_settings, handle_signals=False) as rt, \
            AgentRuntime(role="arm", ident="panda", settings=client_settings, handle_signals=False) as arm:
        outcomes = PickOutcomes(rt, publish=lambda cam, jpeg: drawn.put((cam, jpeg)), quality=90)
        outcomes.start()
        try:
            outcomes.remember("r-1", "overhead", RGB, result)
            other = PickResult(header=Header(), arm="panda", request_id="someone-else", status="failed")
            mine = PickResult(header=Header(), arm="panda", request_id="r-1", status="succeeded", success=True,
                              object_name="mug", lift_height_m=0.15)
            # A new subscription reaches the router a moment after it is declared: put until it is seen
            # (a second copy finds nothing remembered and draws nothing).
            for _ in range(20):
                for pick in (other, mine):
                    arm.put(arm.keys.arm_result("panda"), pick)
                try:
                    camera, jpeg = drawn.get(timeout=0.5)
                    break
                except queue.Empty:
                    continue
            else:
                raise AssertionError("no outcome overlay within 10 s")
            assert outcomes.remembered() == 0
        finally:
            outcomes.stop()
    assert camera == "overhead" and drawn.empty() and outcomes.redrawn == 1
    image = cv2.cvtColor(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert (np.abs(image[:80].astype(int) - SUCCESS_RGB).max(axis=-1) < 40).any()  # the green outcome line
    assert header_lines(result, object_name="mug", verdict=verdict_of(mine))[0][0] == "mug"

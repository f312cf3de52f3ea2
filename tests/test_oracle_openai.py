"""The HTTP oracles against the scripted LMM server on loopback (a real HTTP
server, real httpx, real retries and timeouts)."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from datetime import datetime, timezone

import cv2
import httpx
import numpy as np
import pytest

from reasoner_agent.oracles.base import GridView, OracleError, OracleUnavailable
from reasoner_agent.oracles.chat.ollama import OllamaConfig, OllamaOracle
from reasoner_agent.oracles.chat.openai import OpenAIConfig, OpenAIOracle
from reasoner_agent.oracles.chat.oracle import cell_regex
from reasoner_agent.oracles.chat.reply import parse_cell_reply
from reasoner_agent.oracles.chat.transport import ServerRejected, retry_after_s
from reasoner_agent.oracles.fakes.replies import grid_from_prompt
from reasoner_agent.oracles.fakes.server import FakeLmmServer, Fault
from shared.errors import ConfigError
from tests.helpers.processes import REPO, agent_env

PROMPT = "Pick the best grasp cell of this grid of 4 columns and 3 rows. Answer GRID_CELL: <n> then EXPLANATION."


def make_view(cols: int = 4, rows: int = 3, size: tuple[int, int] = (640, 480)) -> GridView:
    w, h = size
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    return GridView(image=image, raw=image, depth=None, cols=cols, rows=rows,
                    cells_px=np.zeros((cols * rows, 4, 2)), view_from_original=np.eye(2, 3))


def oracle_for(server: FakeLmmServer, **overrides) -> OpenAIOracle:
    settings = dict(base_url=server.base_url, model="fake-vision", backoff_initial_s=0.02, backoff_max_s=0.1)
    settings.update(overrides)
    return OpenAIOracle(OpenAIConfig(**settings))


@pytest.fixture
def server():
    with FakeLmmServer() as srv:
        yield srv


# --------------------------------------------------------------------------- request shape


def test_request_shape_image_first_as_data_url(server, monkeypatch):
    monkeypatch.setenv("LAB_LMM_KEY", "sk-test-123")
    view = make_view()
    with oracle_for(server, api_key_env="LAB_LMM_KEY", max_tokens=77, image_format="png") as oracle:
        answer = oracle.select_cell(view, prompt=PROMPT)
    assert answer.cell == 1 * 4 + 2  # the responder's target (0.5, 0.5) of a 4x3 grid
    (request,) = server.requests
    assert request.path == "/v1/chat/completions"
    assert request.headers["authorization"] == "Bearer sk-test-123"
    body = request.body
    assert body["model"] == "fake-vision" and body["max_tokens"] == 77 and body["stream"] is False
    (message,) = body["messages"]
    assert message["role"] == "user"
    kinds = [part["type"] for part in message["content"]]
    assert kinds == ["image_url", "text"]
    assert message["content"][0]["image_url"]["url"].startswith("data:image/png;base64,")
    assert message["content"][1]["text"] == PROMPT
    mime, data = request.images[0]
    decoded = cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert mime == "image/png" and np.array_equal(decoded, view.image)  # lossless, RGB order kept


def test_jpeg_and_downscale(server):
    with oracle_for(server, max_image_side_px=320) as oracle:  # JPEG is the default
        oracle.select_cell(make_view(), prompt=PROMPT)
    mime, data = server.requests[0].images[0]
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert mime == "image/jpeg" and image.shape[:2] == (240, 320)


def test_no_key_sends_no_authorization(server, monkeypatch):
    for name in ("ORACLE_API_KEY", "OPENAI_API_KEY"):
        monkeypatch.delenv(name, raising=False)
    with oracle_for(server) as oracle:
        assert oracle.describe(make_view().image, prompt="Describe the object.")
    assert "authorization" not in server.requests[0].headers
    assert not server.requests[0].is_grp


# --------------------------------------------------------------------------- replies


MESSY = [
    ("GRID_CELL: 7\nEXPLANATION: the handle", 7, "the handle"),
    ("**GRID_CELL:** 7\n**EXPLANATION:** the handle", 7, "the handle"),
    ("```\nGRID_CELL: (2, 1)\nEXPLANATION: handle\n```", 6, "handle"),
    ("Sure! Looking at the image, the handle is on the right.\n\nGRID_CELL: 11\nEXPLANATION: grip.", 11, "grip."),
    ('```json\n{"explanation": "the rim", "grid_cell": 3}\n```', 3, "the rim"),
    ("I first thought GRID_CELL: 2, but the final answer is GRID_CELL: 5.", 5, ""),
    ("column 1, row 2", 9, ""),
    ("### Answer\n> Grid cell number: 4\n> Explanation: body", 4, "body"),
]


@pytest.mark.parametrize("reply, cell, explanation", MESSY)
def test_messy_replies_over_http(server, reply, cell, explanation):
    server.script(reply)
    with oracle_for(server) as oracle:
        answer = oracle.select_cell(make_view(), prompt=PROMPT)
    assert (answer.cell, answer.error, answer.attempts) == (cell, "", 1)
    assert answer.explanation.startswith(explanation)
    assert answer.raw_reply == reply and answer.wait_s > 0


@pytest.mark.parametrize("reply, why", [
    ("GRID_CELL: 12", "outside cells 0..11"),
    ("GRID_CELL: (4, 0)", "outside cells 0..11"),
    ("I cannot tell.", "no GRID_CELL"),
    ("", "empty reply"),
])
def test_unusable_replies(reply, why):
    parsed = parse_cell_reply(reply, cols=4, rows=3)
    assert parsed.cell is None and why in parsed.error


def test_unusable_reply_is_asked_again_with_a_note(server):
    server.script("I am not sure.", "GRID_CELL: 2\nEXPLANATION: ok")
    with oracle_for(server) as oracle:
        answer = oracle.select_cell(make_view(), prompt=PROMPT)
    assert (answer.cell, answer.attempts) == (2, 2)
    second = server.requests[1].prompt
    assert second.startswith(PROMPT) and "could not be used" in second and "0 to 11" in second


def test_bounded_reasking_then_skipped_with_reason(server):
    server.script("no idea", "GRID_CELL: 99", "still no idea", "GRID_CELL: 1")
    with oracle_for(server, reply_retries=2) as oracle:
        answer = oracle.select_cell(make_view(), prompt=PROMPT)
    assert answer.cell is None and answer.attempts == 3
    assert "no valid cell in 3 replies" in answer.error and "no GRID_CELL" in answer.error
    assert server.stats.requests == 3


# --------------------------------------------------------------------------- retries


def test_429_retry_after_is_honoured(server):
    server.script(Fault(status=429, retry_after="1", message="rate limited"))
    with oracle_for(server) as oracle:  # its own backoff would wait only ~0.02 s
        start = time.monotonic()
        answer = oracle.select_cell(make_view(), prompt=PROMPT)
        elapsed = time.monotonic() - start
    assert answer.cell == 6 and answer.attempts == 2
    assert elapsed >= 1.0 and answer.wait_s >= 1.0


def test_retry_after_forms():
    now = datetime(2026, 1, 1, 12, 0, 0, tzinfo=timezone.utc)
    assert retry_after_s(httpx.Headers({"retry-after": "3"}), now=now) == 3.0
    assert retry_after_s(httpx.Headers({"retry-after": "Thu, 01 Jan 2026 12:00:05 GMT"}), now=now) == 5.0
    assert retry_after_s(httpx.Headers({"retry-after-ms": "250", "retry-after": "9"}), now=now) == 0.25
    assert retry_after_s(httpx.Headers({"retry-after": "soon"}), now=now) is None


def test_500_retried_then_success(server):
    server.script(Fault(status=500), Fault(status=503, error_style="ollama"))
    with oracle_for(server, max_retries=2) as oracle:
        answer = oracle.select_cell(make_view(), prompt=PROMPT)
    assert answer.cell == 6 and answer.attempts == 3 and server.stats.requests == 3


def test_persistent_500_skips_the_pick_with_reason(server):
    server.script(*[Fault(status=500, message="CUDA out of memory")] * 5)
    with oracle_for(server, max_retries=2) as oracle:
        answer = oracle.select_cell(make_view(), prompt=PROMPT)
    assert answer.cell is None and answer.attempts == 3
    assert "HTTP 500" in answer.error and "CUDA out of memory" in answer.error
    assert server.stats.requests == 3


@pytest.mark.parametrize("style", ["openai", "vllm_old", "ollama", "text"])
def test_400_is_not_retried_and_says_why(server, style):
    server.script(Fault(status=400, error_style=style, message="The model `llava` does not exist."))
    with oracle_for(server, max_retries=3) as oracle, pytest.raises(ServerRejected) as info:
        oracle.select_cell(make_view(), prompt=PROMPT)
    assert server.stats.requests == 1
    assert info.value.status == 400 and "The model `llava` does not exist." in str(info.value)
    assert isinstance(info.value, OracleError)


def test_404_hints_at_the_base_url(server):
    with OpenAIOracle(OpenAIConfig(base_url=server.root_url, model="fake-vision")) as oracle:  # no /v1
        with pytest.raises(ServerRejected, match="ends in /v1"):
            oracle.select_cell(make_view(), prompt=PROMPT)


def test_hang_hits_the_read_timeout(server):
    server.script(Fault(status=0, hang_s=20.0), Fault(status=0, hang_s=20.0))
    with oracle_for(server, read_timeout_s=0.3, max_retries=1) as oracle:
        start = time.monotonic()
        with pytest.raises(OracleUnavailable, match=re.escape(server.base_url)):
            oracle.select_cell(make_view(), prompt=PROMPT)
        elapsed = time.monotonic() - start
    assert 0.6 <= elapsed < 5.0 and server.stats.requests == 2


def test_unreachable_server_says_what_to_check():
    with socket_closed_port() as port:
        config = OpenAIConfig(base_url=f"http://127.0.0.1:{port}/v1", model="m", max_retries=1, backoff_initial_s=0.01)
        with OpenAIOracle(config) as oracle, pytest.raises(OracleUnavailable) as info:
            oracle.describe(make_view().image, prompt="Describe.")
    text = str(info.value)
    assert f"127.0.0.1:{port}/v1/chat/completions" in text and "2 attempt" in text and "--base-url" in text


def test_close_cuts_a_long_retry_wait(server):
    server.script(Fault(status=429, retry_after="30"))
    oracle = oracle_for(server)
    outcome: list[BaseException] = []

    def pick() -> None:
        try:
            oracle.select_cell(make_view(), prompt=PROMPT)
        except OracleError as exc:
            outcome.append(exc)

    worker = threading.Thread(target=pick)
    start = time.monotonic()
    worker.start()
    assert server.wait_for_requests(1, timeout_s=5)
    oracle.close()
    worker.join(5)
    assert not worker.is_alive() and time.monotonic() - start < 5 and outcome


def test_concurrent_picks_share_one_oracle():
    with FakeLmmServer(delay_s=0.5) as srv, oracle_for(srv) as oracle:
        answers: list = [None] * 4
        threads = [threading.Thread(target=lambda i=i: answers.__setitem__(i, oracle.select_cell(
            make_view(cols=3 + i, rows=3), prompt=f"grid of {3 + i} columns and 3 rows, GRID_CELL"))) for i in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(10)
        assert [a.cell for a in answers] == [(3 + i) + (3 + i) // 2 for i in range(4)]
        assert srv.stats.max_in_flight >= 2  # the requests overlapped on the server


# --------------------------------------------------------------------------- constrained decoding


def test_json_schema_constraint(server):
    server.script('{"explanation": "handle", "grid_cell": 10}')
    with oracle_for(server, constrain="json_schema") as oracle:
        answer = oracle.select_cell(make_view(), prompt=PROMPT)
    assert answer.cell == 10
    fmt = server.requests[0].body["response_format"]
    assert fmt["type"] == "json_schema"
    assert fmt["json_schema"]["schema"]["properties"]["grid_cell"]["enum"] == list(range(12))


@pytest.mark.parametrize("constrain, key", [("guided_choice", "guided_choice"), ("guided_regex", "guided_regex"),
                                            ("structured_outputs", "structured_outputs")])
def test_vllm_constraints_are_sent(server, constrain, key):
    with oracle_for(server, constrain=constrain) as oracle:
        oracle.select_cell(make_view(), prompt=PROMPT)
        oracle.describe(make_view().image, prompt="Describe.")
    grp, scp = server.requests[0].body, server.requests[1].body
    assert key in grp and key not in scp  # the SCP is free text
    if constrain == "guided_choice":
        assert grp[key] == [f"GRID_CELL: {i}" for i in range(12)]


def test_cell_regex_admits_only_valid_cells():
    regex = re.compile(cell_regex(12))
    assert regex.fullmatch("GRID_CELL: 11\nEXPLANATION: the handle")
    assert regex.fullmatch("GRID_CELL: 0")
    assert not regex.fullmatch("GRID_CELL: 12") and not regex.fullmatch("GRID_CELL: 3 maybe")


# --------------------------------------------------------------------------- ollama native


def test_ollama_native_request_and_reply(server):
    config = OllamaConfig(base_url=server.root_url, model="llama3.2-vision", num_ctx=4096, constrain="json_schema")
    server.script('{"explanation": "grip", "grid_cell": 4}')
    with OllamaOracle(config) as oracle:
        answer = oracle.select_cell(make_view(), prompt=PROMPT)
    assert answer.cell == 4 and answer.explanation == "grip"
    request = server.requests[0]
    assert request.path == "/api/chat" and request.images[0][0] == "image/jpeg"
    body = request.body
    assert body["stream"] is False and body["keep_alive"] == "10m" and body["options"]["num_ctx"] == 4096
    assert body["format"]["properties"]["grid_cell"]["enum"] == list(range(12))
    assert body["messages"][0]["content"] == PROMPT


def test_ollama_missing_model_hint(server):
    server.script(Fault(status=404, error_style="ollama", message="model 'llava' not found"))
    with OllamaOracle(OllamaConfig(base_url=server.root_url, model="llava")) as oracle:
        with pytest.raises(ServerRejected, match="ollama pull"):
            oracle.select_cell(make_view(), prompt=PROMPT)


# --------------------------------------------------------------------------- config and CLI


@pytest.mark.parametrize("changes, words", [
    (dict(image_format="webp"), "['png', 'jpeg']"),
    (dict(constrain="grammar"), "json_schema"),
    (dict(base_url="localhost:8000"), "http://"),
    (dict(model=""), "--model"),
    (dict(max_retries=-1), "0..20"),
])
def test_config_errors_list_the_choices(changes, words):
    settings = dict(base_url="http://127.0.0.1:8000/v1", model="m") | changes
    with pytest.raises(ConfigError, match=re.escape(words)):
        OpenAIConfig(**settings)
    with pytest.raises(ConfigError, match="--oracle openai"):
        OllamaConfig(base_url="http://127.0.0.1:11434/v1", model="m")


def test_grid_size_read_from_prompts():
    assert grid_from_prompt("a grid of 5 columns and 4 rows") == (5, 4)
    assert grid_from_prompt("3 rows by 7 columns") == (7, 3)
    assert grid_from_prompt("the 6x3 grid") == (6, 3)


def test_fake_server_command_line():
    proc = subprocess.Popen([sys.executable, "-m", "reasoner_agent.oracles.fakes.server", "--port", "0",
                             "--delay", "0.05", "--target", "0.9,0.1"],
                            stdout=subprocess.PIPE, text=True, cwd=REPO, env=agent_env())
    try:
        line = proc.stdout.readline()
        base_url = re.search(r"(http://\S+/v1)", line).group(1)
        with OpenAIOracle(OpenAIConfig(base_url=base_url, model="fake-vision")) as oracle:
            assert oracle.select_cell(make_view(), prompt=PROMPT).cell == 3  # top-right cell of 4x3
    finally:
        proc.terminate()
        assert proc.wait(10) == 0


class socket_closed_port:
    """A loopback port that nothing listens on (bound, then released)."""

    def __enter__(self) -> int:
        import socket

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]

    def __exit__(self, *exc: object) -> None:
        pass


def test_a_pick_the_server_keeps_failing_is_skipped_and_recorded(server):
    from reasoner_agent.method.config import MethodConfig
    from reasoner_agent.method.pipeline import predict_grasp

    server.script("A mug with a handle.", *[Fault(status=500, message="worker died")] * 3)
    with oracle_for(server, max_retries=2) as oracle:
        result = predict_grasp(make_view().image, oracle=oracle, config=MethodConfig(schedule="sequential"))
    first = result.picks[0]
    assert first.skipped and first.cell is None and "HTTP 500" in first.reason and "worker died" in first.reason
    assert result.skipped_picks == 1 and result.ok and all(not p.skipped for p in result.picks[1:])

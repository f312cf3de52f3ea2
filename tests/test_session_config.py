"""Zenoh flags override a config file only when given; every agent logs losing and regaining its session."""

from __future__ import annotations

import json
import logging
import threading

import zenoh

from shared.session import CELL_RETRY, AgentRuntime, ZenohSettings, add_zenoh_arguments, build_config, settings_from_args
from tests.helpers.processes import start_router


def settings_for(argv: list[str]) -> ZenohSettings:
    import argparse

    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    return settings_from_args(parser.parse_args(argv))


def value(conf: zenoh.Config, path: str):
    return json.loads(conf.get_json(path))


def test_a_file_s_mode_and_retry_stand_unless_a_flag_is_given(tmp_path) -> None:
    path = tmp_path / "client.json5"
    path.write_text('{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:7447"], '
                    'retry: { period_init_ms: 500, period_max_ms: 2000, period_increase_factor: 1.5 } } }')
    from_file = build_config(settings_for(["--config", str(path)]))
    assert value(from_file, "mode") == "client"
    assert value(from_file, "connect/retry") == {"period_init_ms": 500, "period_max_ms": 2000, "period_increase_factor": 1.5}
    assert value(build_config(settings_for(["--config", str(path), "--mode", "peer"])), "mode") == "peer"
    plain = build_config(settings_for([]))
    assert value(plain, "mode") == "peer" and value(plain, "connect/retry") == CELL_RETRY


class _Seen(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.lost, self.up = threading.Event(), threading.Event()

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if "lost the session with router" in text:
            self.lost.set()
        elif "session with router" in text and self.lost.is_set():
            self.up.set()


def test_an_agent_logs_losing_and_regaining_its_router() -> None:
    router = start_router()
    port = int(router.endpoint.rsplit(":", 1)[1])
    seen = _Seen()
    logger = logging.getLogger("oracle.probe")
    logger.addHandler(seen)
    logger.setLevel(logging.INFO)
    try:
        with AgentRuntime(role="probe", settings=ZenohSettings(mode="client", connect=(router.endpoint,)),
                          handle_signals=False):
            router.stop()
            assert seen.lost.wait(10)
            router = start_router(port)
            assert seen.up.wait(10)
    finally:
        logger.removeHandler(seen)
        logger.setLevel(logging.NOTSET)
        router.stop()

"""``oracle-grasp camera`` argument handling: clear errors before anything opens."""

from __future__ import annotations

import pytest

from camera_agent.cli import build_parser, main, parse_size
from shared.errors import ConfigError


def test_size_parsing():
    assert parse_size("320x240") == (320, 240)
    assert parse_size("auto") == (None, None)
    with pytest.raises(ConfigError, match="expected WIDTHxHEIGHT"):
        parse_size("big")


@pytest.mark.parametrize("argv, message", [
    (["--size", "wide"], "--size 'wide': expected WIDTHxHEIGHT"),
    (["--rate", "0"], "rate 0.0 Hz: expected 0 < rate"),
    (["--jpeg-quality", "101", "--rgb-encoding", "jpeg"], "jpeg quality 101: expected 1..100"),
    (["--camera", "a/b"], "invalid camera name 'a/b'"),
    (["--source", "files", "/nonexistent/frames"], "/nonexistent/frames: no such file or folder"),
])
def test_bad_options_exit_2_with_the_reason(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_path_rules(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--source", "files"])
    assert exc.value.code == 2 and "--source files needs PATH" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["some/folder"])
    assert "did you mean --source files" in capsys.readouterr().err


def test_help_names_every_option():
    text = build_parser().format_help()
    for flag in ("--source", "--world", "--camera", "--rate", "--size", "--scene", "--shadows", "--loop",
                 "--rgb-encoding", "--depth-encoding", "--jpeg-quality", "--connect", "--prefix"):
        assert flag in text

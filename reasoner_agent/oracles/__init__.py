"""Oracles by name: :func:`make_oracle` builds one from keyword options.

Backends are imported only when asked for, so a machine without a model
server (or without one backend's dependencies) still runs the others.

Backends live by family: ``geometric/`` (the geometric and annotation
oracles, no weights), ``chat/`` (LMM servers over HTTP), ``fakes/``
(scripted answers and a scripted LMM server for tests and replays).

- ``scripted``: answers from a script (tests, replays of ``predict --json``);
  options ``script`` (a JSON file) or ``answers``, ``context``;
- ``geometric``: reasons from the RGB-D pixels, no weights;
- ``annotation``: the scene's ground-truth grasps (simulation);
- ``openai``: an OpenAI-compatible chat server (:class:`~.openai.OpenAIConfig` fields);
- ``ollama``: Ollama's native API (:class:`~.ollama.OllamaConfig` fields).

A backend module is built by its ``create(**opts)`` when it has one, else
by its ``<Name>Oracle`` class, given a ``<Name>Config(**opts)`` when the
module defines that config class, or the options themselves otherwise.
"""

from __future__ import annotations

import importlib

from reasoner_agent.oracles.base import Oracle
from shared.errors import ConfigError
from shared.oracle_names import ORACLE_NAMES

BACKENDS = {
    "scripted": "reasoner_agent.oracles.fakes.scripted",
    "geometric": "reasoner_agent.oracles.geometric.oracle",
    "annotation": "reasoner_agent.oracles.geometric.annotation",
    "openai": "reasoner_agent.oracles.chat.openai",
    "ollama": "reasoner_agent.oracles.chat.ollama",
}
# Keyed by shared.oracle_names.ORACLE_NAMES (a test keeps the two the same).


def make_oracle(name: str, **opts) -> Oracle:
    """The oracle called ``name``, configured by ``opts``.

    Raises ConfigError when the name is unknown, its backend is not
    installed, or an option is not one it takes.
    """
    if name not in BACKENDS:
        raise ConfigError(f"unknown oracle {name!r}; expected one of: {', '.join(ORACLE_NAMES)}")
    if name == "scripted":
        return _scripted(**opts)
    try:
        module = importlib.import_module(BACKENDS[name])
    except ModuleNotFoundError as exc:
        raise ConfigError(f"oracle {name!r} is not available in this installation ({exc})") from exc
    try:
        return _build(module, name, opts)
    except TypeError as exc:
        raise ConfigError(f"oracle {name!r}: bad options {sorted(opts)}: {exc}") from exc


def _build(module, name: str, opts: dict) -> Oracle:
    create = getattr(module, "create", None)
    if callable(create):
        return create(**opts)
    stem = {"openai": "OpenAI"}.get(name, name.capitalize())
    cls = getattr(module, f"{stem}Oracle", None)
    if cls is None:
        raise ConfigError(f"oracle {name!r}: {module.__name__} has neither create() nor {stem}Oracle")
    config_cls = getattr(module, f"{stem}Config", None)
    return cls(config_cls(**opts)) if config_cls is not None else cls(**opts)


def _scripted(*, script: str | None = None, **opts) -> Oracle:
    from reasoner_agent.oracles.fakes.scripted import ScriptedOracle

    if script is not None:
        return ScriptedOracle.from_file(script, **opts)
    try:
        return ScriptedOracle(**opts)
    except TypeError as exc:
        raise ConfigError(f"oracle 'scripted': bad options {sorted(opts)}: {exc}") from exc

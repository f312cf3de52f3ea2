"""The oracles' names: the one list that the reasoner's factory, its flags
and the clients that start a cell (demo, eval) all read.

The reasoner builds an oracle by one of these names (``make_oracle``); a
client only passes the name on ``oracle-grasp reasoner --oracle``, so it
needs the names and not the oracles.
"""

from __future__ import annotations

ORACLE_NAMES = ("scripted", "geometric", "annotation", "openai", "ollama")
# The oracles that talk to an LMM server over HTTP: they need --base-url and --model.
HTTP_ORACLES = ("openai", "ollama")
# What a client can start a cell with: every oracle but ``scripted``, whose answers come from a file.
CELL_ORACLES = tuple(name for name in ORACLE_NAMES if name != "scripted")

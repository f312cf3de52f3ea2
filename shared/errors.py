"""Exceptions shared by every agent.

    OracleGraspError
     ├── SchemaError      a payload does not match its message schema
     ├── ConfigError      a flag, a config file or an option is invalid
     └── Stopped          a stop came before the agent was up (e.g. while waiting for its router)
"""

from __future__ import annotations


class OracleGraspError(Exception):
    """Root of every error this project raises on purpose."""


class SchemaError(OracleGraspError):
    """A payload does not match its schema.

    The message always names the schema, the field (a dotted path) and what
    was expected, so that a log line alone says what the sender got wrong.
    """

    def __init__(self, schema: str, field: str, expected: str, got: str | None = None) -> None:
        self.schema = schema
        self.field = field
        self.expected = expected
        self.got = got
        detail = f"{schema}: field '{field}': expected {expected}"
        if got is not None:
            detail += f", got {got}"
        super().__init__(detail)


class ConfigError(OracleGraspError):
    """A flag, a config file or a method option is invalid."""


class Stopped(OracleGraspError):
    """A stop (Ctrl-C, SIGTERM) came before the agent was up: not a failure, the agent exits 0."""

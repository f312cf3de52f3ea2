"""Errors of the recording package.

    OracleGraspError                (shared.errors)
     └── RecordingError             a recording cannot be read, written or recovered
"""

from __future__ import annotations

from shared.errors import OracleGraspError


class RecordingError(OracleGraspError):
    """A recording cannot be read, written or recovered; the message names the file."""

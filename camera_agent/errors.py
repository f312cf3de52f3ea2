"""Errors of the camera agent.

    OracleGraspError                 (shared.errors)
     └── CameraError                 the camera cannot produce frames
          ├── SceneError             a scene does not compile or lacks the camera
          └── SourceError            a files source is missing, unreadable or inconsistent
"""

from __future__ import annotations

from shared.errors import OracleGraspError


class CameraError(OracleGraspError):
    """Root of the camera agent's errors."""


class SceneError(CameraError):
    """A MuJoCo scene does not compile, or has no camera of the asked name."""


class SourceError(CameraError):
    """A files source cannot be read; the message names the file."""

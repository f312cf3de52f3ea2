"""Errors of the arm agent.

    OracleGraspError                 (shared.errors)
     ├── ConfigError                 a flag, an object or a scene that cannot be built: the
     │                               agent reports it (an ``error`` PickResult) and goes on
     └── ArmError                    the arm's own root
          ├── GraspRefused           a grasp failed a safety check (arm_agent.safety): the arm
          │                          does not move and a ``refused`` PickResult says which check
          └── DeprojectionError      the grasp's depth or points are invalid or do not match its
                                     frame (arm_agent.deproject); refused as check ``depth``
"""

from __future__ import annotations

from shared.errors import OracleGraspError


class ArmError(OracleGraspError):
    """Root of the arm agent's errors."""

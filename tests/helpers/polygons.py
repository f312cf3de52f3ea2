"""Polygons for the method's geometry tests."""

from __future__ import annotations

from reasoner_agent.method.geometry import as_polygon


def rect(u0, v0, u1, v1):
    """The axis-aligned rectangle from (u0, v0) to (u1, v1), as the method's polygon."""
    return as_polygon([(u0, v0), (u1, v0), (u1, v1), (u0, v1)])

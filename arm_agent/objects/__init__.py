"""The library of everyday objects, each built from primitives with its grasp annotations.

``LIBRARY`` maps a name to its :class:`ObjectSpec`; :func:`get_object` looks
one up and raises ConfigError naming those that exist when it is not there.
"""

from __future__ import annotations

from arm_agent.objects import household, kitchen, tools
from arm_agent.objects.base import ObjectSpec, jitter_palette
from shared.errors import ConfigError

LIBRARY: dict[str, ObjectSpec] = {o.name: o for o in kitchen.OBJECTS + tools.OBJECTS + household.OBJECTS}


def object_names() -> list[str]:
    """Every object's name, in library order."""
    return list(LIBRARY)


def get_object(name: str) -> ObjectSpec:
    """The object called ``name``; raises ConfigError listing the names that exist."""
    try:
        return LIBRARY[name]
    except KeyError:
        raise ConfigError(f"no object {name!r} in the library; available: {', '.join(LIBRARY)}") from None


__all__ = ["LIBRARY", "ObjectSpec", "get_object", "jitter_palette", "object_names"]

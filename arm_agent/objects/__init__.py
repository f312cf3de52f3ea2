"""The objects a scene can hold: the library built from primitives, the scanned library, and files.

``LIBRARY`` maps a name to its :class:`ObjectSpec` (primitives with grasp
annotations: what a scene drawn from a seed alone holds). :func:`get_object`
also takes the name of a scanned object (:mod:`arm_agent.objects.scanned`,
when its assets are installed) or the path of an object file
(:mod:`arm_agent.objects.files`); it raises ConfigError naming what exists.
"""

from __future__ import annotations

from arm_agent.objects import household, kitchen, scanned, tools
from arm_agent.objects.base import ObjectSpec, jitter_palette
from arm_agent.objects.files import FileObject, is_object_path, load_object_file
from shared.errors import ConfigError

LIBRARY: dict[str, ObjectSpec] = {o.name: o for o in kitchen.OBJECTS + tools.OBJECTS + household.OBJECTS}

SceneObject = ObjectSpec | FileObject


def object_names() -> list[str]:
    """Every library object's name, in library order, then the scanned objects' (when installed)."""
    return list(LIBRARY) + scanned.names()


def get_object(name: str) -> SceneObject:
    """The object called ``name`` (library, scanned) or in the file ``name``; raises ConfigError otherwise."""
    if name in LIBRARY:
        return LIBRARY[name]
    if scanned.is_scanned(name):
        return scanned.load(name)
    if is_object_path(name):
        return load_object_file(name)
    raise ConfigError(f"no object {name!r}: give a library object ({', '.join(LIBRARY)}), "
                      f"a scanned one ({scanned.availability()}) or an object file (.xml, .obj, .stl)")


__all__ = ["LIBRARY", "FileObject", "ObjectSpec", "SceneObject", "get_object", "jitter_palette", "object_names"]

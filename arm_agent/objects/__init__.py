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

# Files loaded with options (a mesh's mass and scale), found again by their path on every reset.
_ADDED: dict[str, FileObject] = {}


def add_object_file(path: str, *, mass_kg: float = 0.2, scale: float = 1.0) -> FileObject:
    """Load the object file ``path`` with these options; later lookups of ``path`` get it. Raises ConfigError."""
    obj = load_object_file(path, mass_kg=mass_kg, scale=scale)
    _ADDED[path] = obj
    return obj


def object_names() -> list[str]:
    """Every library object's name, in library order (what a scene drawn from a seed alone holds)."""
    return list(LIBRARY)


def reset_names() -> list[str]:
    """Every name a reset can take: the library's, then the scanned objects' (when installed)."""
    return object_names() + scanned.names()


def get_object(name: str) -> SceneObject:
    """The object called ``name`` (library, scanned) or in the file ``name``; raises ConfigError otherwise."""
    if name in LIBRARY:
        return LIBRARY[name]
    if name in _ADDED:
        return _ADDED[name]
    if scanned.is_scanned(name):
        return scanned.load(name)
    if is_object_path(name):
        return load_object_file(name)
    raise ConfigError(f"no object {name!r} in the library; available: {', '.join(LIBRARY)}; scanned: "
                      f"{scanned.availability()}; or the path of an object file (.xml, .obj, .stl)")


__all__ = ["LIBRARY", "FileObject", "add_object_file", "ObjectSpec", "SceneObject", "get_object", "jitter_palette", "object_names", "reset_names"]

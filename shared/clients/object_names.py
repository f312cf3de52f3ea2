"""Object names as a person types them, resolved against the arm's library.

``frying_pan``, ``Frying-Pan`` and ``frying pan`` all name the library's
``frying pan``: shells and comma lists make spaces awkward, so underscores
and dashes stand for spaces and case does not matter.
"""

from __future__ import annotations

from shared.errors import ConfigError


def _canonical(name: str) -> str:
    return " ".join(name.replace("_", " ").replace("-", " ").lower().split())


def resolve_object(name: str, library: list[str]) -> str:
    """The library's spelling of ``name``; raises ConfigError listing the library."""
    by_canonical = {_canonical(n): n for n in library}
    found = by_canonical.get(_canonical(name))
    if found is None:
        raise ConfigError(f"unknown object {name!r}; the library has: {', '.join(library)}")
    return found


def resolve_objects(spec: str, library: list[str]) -> list[str]:
    """``'all'`` or a comma list (``mug,hammer,frying_pan``) as library names, in the order given.

    Every name is checked before any is used: the error lists all unknown ones.
    """
    if spec.strip() == "all":
        return list(library)
    names = [n.strip() for n in spec.split(",") if n.strip()]
    if not names:
        raise ConfigError(f"--objects {spec!r}: expected 'all' or a comma list of objects, e.g. mug,hammer")
    resolved, unknown = [], []
    for name in names:
        try:
            resolved.append(resolve_object(name, library))
        except ConfigError:
            unknown.append(name)
    if unknown:
        raise ConfigError(f"unknown object{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}; "
                          f"the library has: {', '.join(library)}")
    return resolved

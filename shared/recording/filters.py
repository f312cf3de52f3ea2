"""Key-expression filters for record and replay: include and exclude lists."""

from __future__ import annotations

import zenoh

from shared.bounded import BoundedDict
from shared.errors import ConfigError


def parse_key_expressions(exprs: tuple[str, ...] | list[str], *, what: str) -> tuple[zenoh.KeyExpr, ...]:
    """Validate Zenoh key expressions; raises ConfigError naming the flag and the bad one."""
    parsed = []
    for expr in exprs:
        try:
            parsed.append(zenoh.KeyExpr(expr))
        except zenoh.ZError as exc:
            reason = str(exc).split(" at ", 1)[0]
            raise ConfigError(f"{what} {expr!r} is not a Zenoh key expression ({reason}); e.g. 'oracle/**' or 'oracle/camera/*/rgbd'") from exc
    return tuple(parsed)


class KeyFilter:
    """Accepts a concrete key when some include expression (or none given)
    matches it and no exclude expression does. Decisions are cached per key:
    a recording has a handful of keys and millions of samples."""

    def __init__(self, *, include: tuple[str, ...] = (), exclude: tuple[str, ...] = ()) -> None:
        self._include = parse_key_expressions(include, what="key")
        self._exclude = parse_key_expressions(exclude, what="exclude")
        self._cache: dict[str, bool] = {}

    def accepts(self, key: str) -> bool:
        decision = self._cache.get(key)
        if decision is None:
            decision = self._cache[key] = self._decide(key)
        return decision

    def _decide(self, key: str) -> bool:
        included = not self._include or any(expr.intersects(key) for expr in self._include)
        return included and not any(expr.intersects(key) for expr in self._exclude)


OWNER_CACHE = 4096


class FirstMatch:
    """Overlapping subscriptions deliver a sample once each: the first
    expression that matches a key owns it, the others let it pass."""

    def __init__(self, exprs: tuple[str, ...]) -> None:
        self._exprs = parse_key_expressions(exprs, what="key")
        # A cache (an evicted key is looked up again): keys come off the wire, so it is bounded.
        self._owner: BoundedDict[str, int] = BoundedDict(max_keys=OWNER_CACHE)

    def owns(self, index: int, key: str) -> bool:
        """Whether subscription ``index`` (into ``exprs``) handles ``key``."""
        owner = self._owner.get(key)
        if owner is None:
            owner = self._owner[key] = next(i for i, e in enumerate(self._exprs) if e.intersects(key))
        return owner == index


def without_covered(exprs: tuple[str, ...]) -> tuple[str, ...]:
    """Drop expressions that another one in the list already includes
    (``oracle/camera/**`` under ``oracle/**``), keeping the first of equals."""
    parsed = parse_key_expressions(exprs, what="key")
    kept: list[int] = []
    for i, expr in enumerate(parsed):
        covered = any(
            other.includes(expr) and (not expr.includes(other) or j < i)
            for j, other in enumerate(parsed) if j != i
        )
        if not covered:
            kept.append(i)
    return tuple(exprs[i] for i in kept)

"""Which reasoner of the pool serves a request attempt: settled by every reasoner alike, from the bids alone.

Every reasoner hears every request and bids on it (:class:`~shared.pool_messages.PoolBid`);
every reasoner collects every bid, and each settles the attempt with the same
rule over the same bids, so they agree on one winner without a broker:

1. a reasoner that already serves the request (an earlier attempt) keeps it;
2. a member that joined within the last window wins only when no older member
   bid (the others may not have known it when they settled);
3. else the lowest load wins: what it had in flight when it bid, plus the
   earlier attempts (in the canonical order: request wall time, then key) it
   had bid on without knowing their outcome and that it won, over its
   capacity; so a burst of requests spreads as if they came one by one;
4. ties go to a hash of the attempt and the reasoner (the same everywhere).

An attempt is settled once every member known when it opened has bid, or
``window_s`` after it opened (a member that stopped answering cannot hold the
pool up). A member whose pool token goes loses its bids in open attempts. Pure
code, no Zenoh: :mod:`reasoner_agent.pool` feeds it.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

from shared.pool_messages import PoolBid

SETTLED_KEPT_S = 300.0  # settled winners are remembered this long (later bids may name them as pending)


def attempt_key(request_id: str, attempt: int) -> str:
    return f"{request_id}#{attempt}"


@dataclass(frozen=True)
class Settled:
    winner: str | None
    order: tuple[int, str]
    at_s: float


@dataclass
class Attempt:
    """One request attempt being settled. ``order`` is the same on every member."""

    key: str
    order: tuple[int, str]
    opened_s: float
    expected: set[str]
    bids: dict[str, PoolBid] = field(default_factory=dict)

    def complete(self, now_s: float, window_s: float) -> bool:
        return self.expected <= self.bids.keys() or now_s - self.opened_s >= window_s


class AuctionBook:
    """The attempts open on this member and the winners of settled ones. Not thread-safe: one dispatcher owns it."""

    def __init__(self, *, window_s: float) -> None:
        self.window_s = window_s
        self.open: dict[str, Attempt] = {}
        self.settled: dict[str, Settled] = {}

    def add_bid(self, bid: PoolBid, *, members: set[str], now_s: float) -> None:
        """Record a bid (ours or another's); opens the attempt if it is new here. Bids on settled attempts are late."""
        key = attempt_key(bid.request_id, bid.attempt)
        if key in self.settled:
            return
        att = self.open.get(key)
        if att is None:
            att = self.open[key] = Attempt(key=key, order=(bid.request_wall_ns, key), opened_s=now_s,
                                           expected=set(members))
        att.bids[bid.reasoner] = bid

    def member_gone(self, reasoner: str) -> None:
        for att in self.open.values():
            att.expected.discard(reasoner)
            att.bids.pop(reasoner, None)

    def pending_of(self, reasoner: str) -> list[str]:
        """The open attempts ``reasoner`` has bid on."""
        return [key for key, att in self.open.items() if reasoner in att.bids]

    def settle(self, now_s: float) -> list[tuple[str, str | None]]:
        """Settle what can be, in the canonical order: [(key, winner or None)]. An attempt waits while an earlier
        one its bids depend on is still open."""
        done = []
        for att in sorted(self.open.values(), key=lambda a: a.order):
            if not att.complete(now_s, self.window_s) or self._blocked(att):
                continue
            winner = self._winner(att)
            self.settled[att.key] = Settled(winner=winner, order=att.order, at_s=now_s)
            del self.open[att.key]  # at once: a later attempt depending on this one settles in the same pass
            done.append((att.key, winner))
        for key in [k for k, s in self.settled.items() if now_s - s.at_s > SETTLED_KEPT_S]:
            del self.settled[key]
        return done

    def next_deadline_s(self) -> float | None:
        """When the earliest open attempt settles by its window (monotonic s), None when none is open."""
        return min((a.opened_s + self.window_s for a in self.open.values()), default=None)

    # ------------------------------------------------------------------ the rule

    def _blocked(self, att: Attempt) -> bool:
        return any(dep in self.open and self.open[dep].order < att.order
                   for bid in att.bids.values() for dep in bid.pending)

    def _winner(self, att: Attempt) -> str | None:
        bids = [b for b in att.bids.values() if not b.declined]
        if not bids:
            return None
        return min(bids, key=lambda b: self._score(att, b)).reasoner

    def _score(self, att: Attempt, bid: PoolBid) -> tuple[int, int, float, int]:
        won_earlier = 0
        for dep in bid.pending:
            done = self.settled.get(dep)
            won_earlier += int(done is not None and done.winner == bid.reasoner and done.order < att.order)
        load = (bid.in_flight + won_earlier) / bid.capacity
        return (0 if bid.serving else 1, int(bid.joining), load, zlib.crc32(f"{att.key}/{bid.reasoner}".encode()))


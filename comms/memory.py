"""An in-memory transport with the same interface as Zenoh's, for fast tests.

Every :class:`MemoryTransport` attached to one :class:`MemoryHub` hears the others, in
publication order, on one event loop. It is a test double for the network, never a
stand-in for the system under test.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

from mypy_extensions import mypyc_attr

from comms.keys import key_matches
from comms.transport import DEFAULT_QUEUE, Delivery, Subscription


@dataclass
class MemoryHub:
    """The shared medium: subscriptions, token watches and live tokens."""

    subs: list[tuple[str, Subscription]] = field(default_factory=list)
    watches: list[tuple[str, Subscription]] = field(default_factory=list)
    tokens: dict[str, int] = field(default_factory=dict)
    generation: int = 0  # changes with ``subs``: the transports' routes are made anew

    def _announce(self, key: str, alive: bool) -> None:
        for expr, sub in self.watches:
            if key_matches(expr, key):
                sub.push(Delivery(key, b"", alive))


class _MemoryToken:
    def __init__(self, hub: MemoryHub, key: str) -> None:
        self._hub, self._key, self._open = hub, key, True
        hub.tokens[key] = hub.tokens.get(key, 0) + 1
        if hub.tokens[key] == 1:
            hub._announce(key, True)

    def close(self) -> None:
        if not self._open:
            return
        self._open = False
        self._hub.tokens[self._key] -= 1
        if self._hub.tokens[self._key] == 0:
            del self._hub.tokens[self._key]
            self._hub._announce(self._key, False)


@mypyc_attr(allow_interpreted_subclasses=True)  # a test's transport that loses messages
class MemoryTransport:
    """One endpoint on a :class:`MemoryHub`."""

    def __init__(self, hub: MemoryHub) -> None:
        self._hub = hub
        self._mine: list[Subscription] = []
        self._tokens: list[_MemoryToken] = []
        self._routes: dict[tuple[str, bool], list[Subscription]] = {}
        self._generation = -1
        self.published = 0
        self.published_bytes = 0

    def publish(self, key: str, payload: bytes, remote_only: bool = False) -> None:
        self.published += 1
        self.published_bytes += len(payload)
        delivery = Delivery(key, payload, shared=True)  # frozen: one for every subscription
        for sub in self._route(key, remote_only):
            sub.push(delivery)

    def advertise(self, key: str, remote_only: bool = False) -> None:
        pass  # nothing to declare in memory

    def _route(self, key: str, remote_only: bool) -> list[Subscription]:
        """The subscriptions a publication on ``key`` reaches (made once per key and set of
        subscriptions)."""
        if self._generation != self._hub.generation:
            self._routes.clear()
            self._generation = self._hub.generation
        route = self._routes.get((key, remote_only))
        if route is None:
            route = self._routes[(key, remote_only)] = [
                sub for expr, sub in self._hub.subs
                if key_matches(expr, key) and not (remote_only and sub in self._mine)]
        return route

    def subscribe(self, *key_exprs: str, maxsize: int = DEFAULT_QUEUE, pulled: bool = False
                  ) -> Subscription:
        # ``pulled`` changes nothing here: every delivery is made on the loop's thread.
        sub = Subscription(asyncio.get_running_loop(), maxsize)
        self._hub.subs.extend((expr, sub) for expr in key_exprs)
        self._hub.generation += 1
        self._mine.append(sub)
        return sub

    def declare_token(self, key: str) -> _MemoryToken:
        token = _MemoryToken(self._hub, key)
        self._tokens.append(token)
        return token

    async def present_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        return [key for key in self._hub.tokens if key_matches(key_expr, key)]

    def watch_tokens(self, key_expr: str, maxsize: int = DEFAULT_QUEUE) -> Subscription:
        sub = Subscription(asyncio.get_running_loop(), maxsize)
        for key in self._hub.tokens:
            if key_matches(key_expr, key):
                sub.push(Delivery(key, b"", True))
        self._hub.watches.append((key_expr, sub))
        self._mine.append(sub)
        return sub

    def close(self) -> None:
        for token in self._tokens:
            token.close()
        for sub in self._mine:
            sub.closed = True
        self._hub.subs = [(e, s) for e, s in self._hub.subs if s not in self._mine]
        self._hub.generation += 1
        self._hub.watches = [(e, s) for e, s in self._hub.watches if s not in self._mine]
        self._mine.clear()

"""The Zenoh transport: the one module of decoynet that imports ``zenoh``.

zenoh-python is synchronous and calls back on its own threads. Each callback does one
thing: hand the bytes to the event loop and return (a slow callback stalls the whole
link). Publishers are declared once per key and reused; every subscriber, token and the
session itself are undeclared on every exit path, since a callable subscriber left alive
at interpreter exit hangs the process.

decoynet's processes run Zenoh's own runtime on one thread that also calls the callbacks
(:func:`comms.session.use_one_thread_runtime`, at their entry points, before this module
is imported); a library user's process keeps Zenoh's default.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import re
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import zenoh

from comms.errors import TransportError
from comms.session import SessionConfig
from comms.transport import DEFAULT_QUEUE, Delivery, Pulled, Subscription

log = logging.getLogger(__name__)

#: The priority of everything decoynet publishes: above a client's default (``DATA``), so
#: that what a flooding client sends waits in a queue of its own, and is dropped there,
#: when a link cannot take it all (measured: observations lost to a flood's queue left
#: every agent a tick behind the world).
RUN_PRIORITY = zenoh.Priority.DATA_HIGH

_RUST_PLACE = re.compile(r"\s+at\s+/\S+?\.rs:\d+\.?")


def _said(exc: Exception) -> str:
    """What Zenoh said, without the Rust source places it appends."""
    return _RUST_PLACE.sub("", str(exc))


def zenoh_config(cfg: SessionConfig) -> Any:
    """A ``zenoh.Config`` from decoynet's session settings."""
    try:
        conf = zenoh.Config.from_file(str(cfg.config_file)) if cfg.config_file else zenoh.Config()
        conf.insert_json5("mode", json.dumps(cfg.mode))
        if cfg.listen or not cfg.config_file:
            conf.insert_json5("listen/endpoints", json.dumps(list(cfg.listen)))
        if cfg.connect or not cfg.config_file:
            conf.insert_json5("connect/endpoints", json.dumps(list(cfg.connect)))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
        # Oversized messages are dropped by Zenoh, before Python (or, at the run's router,
        # before anyone else) sees them.
        conf.insert_json5("low_pass_filter", json.dumps([{
            "id": "max-message-size", "flows": ["ingress"], "key_exprs": ["**"],
            "messages": ["put", "delete", "query", "reply"],
            "size_limit": cfg.max_message_bytes}]))
        if cfg.mode == "router":
            # A router that blocks on one link that does not drain (a client that floods or
            # stops reading) stalls its whole runtime, every other link's keep-alives with
            # it, until the leases expire. It drops what that link cannot take instead;
            # lock-step asks again for anything lost.
            conf.insert_json5("qos/network", json.dumps([{
                "id": "never-block-on-a-link", "flows": ["egress"], "key_exprs": ["**"],
                "messages": ["put", "delete"], "overwrite": {"congestion_control": "drop"}}]))
        if cfg.mode == "client":
            # Wait for the router (the world) to come up, then fail with a clear error.
            conf.insert_json5("connect/timeout_ms", json.dumps(int(1e3 * cfg.connect_timeout_s)))
            conf.insert_json5("connect/retry", json.dumps(
                {"period_init_ms": 20, "period_max_ms": 500, "period_increase_factor": 2}))
    except zenoh.ZError as exc:
        raise TransportError(f"invalid Zenoh configuration: {_said(exc)}") from exc
    return conf


class _ZenohToken:
    def __init__(self, token: Any) -> None:
        self._token: Any = token

    def close(self) -> None:
        if self._token is not None:
            token, self._token = self._token, None
            with contextlib.suppress(zenoh.ZError):  # the session is already closed
                token.undeclare()


class ZenohTransport:
    """A :class:`~comms.transport.Transport` over one Zenoh session.

    Open it with :meth:`open`, an async context manager that closes everything it made.
    """

    def __init__(self, session: Any, loop: asyncio.AbstractEventLoop) -> None:
        self._session: Any = session
        self._loop = loop
        self._publishers: dict[tuple[str, bool], Any] = {}
        self._declared: list[Any] = []
        self._subs: list[Subscription] = []
        self._tokens: list[_ZenohToken] = []
        self.published = 0
        self.published_bytes = 0

    @classmethod
    @asynccontextmanager
    async def open(cls, cfg: SessionConfig) -> AsyncIterator[ZenohTransport]:
        """Open a session with ``cfg``; close it and everything declared on exit."""
        conf = zenoh_config(cfg)
        try:
            session = await asyncio.to_thread(zenoh.open, conf)
        except zenoh.ZError as exc:
            raise TransportError(f"cannot open a Zenoh session ({cfg.mode}, listen="
                                 f"{list(cfg.listen)}, connect={list(cfg.connect)}): {_said(exc)}"
                                 ) from exc
        transport = cls(session, asyncio.get_running_loop())
        try:
            yield transport
        finally:
            transport.close()

    @property
    def zid(self) -> str:
        """This session's Zenoh id."""
        return str(self._session.zid())

    def publish(self, key: str, payload: bytes, remote_only: bool = False) -> None:
        """Put ``payload`` on ``key`` (reliable, blocking on congestion, at
        :data:`RUN_PRIORITY`); with ``remote_only``, to other sessions only. Not
        ``express``: through a router it lost a message and hung a lock-step tick, in
        every one of three runs measured."""
        pub = self._publishers.get((key, remote_only))
        if pub is None:
            pub = self._declare(key, remote_only)
        try:
            pub.put(payload)
        except zenoh.ZError as exc:
            raise TransportError(f"cannot publish on {key}: {_said(exc)}") from exc
        self.published += 1
        self.published_bytes += len(payload)

    def advertise(self, key: str, remote_only: bool = False) -> None:
        """Declare the publisher of ``key`` now (half a millisecond each, measured: the
        256 observations of a swarm's first tick waited for 256 of them)."""
        if (key, remote_only) not in self._publishers:
            self._declare(key, remote_only)

    def _declare(self, key: str, remote_only: bool) -> Any:
        where = zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY
        try:
            pub = self._session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK,
                priority=RUN_PRIORITY, allowed_destination=where,
            )
        except zenoh.ZError as exc:
            raise TransportError(f"cannot publish on {key}: {_said(exc)}") from exc
        self._publishers[(key, remote_only)] = pub
        return pub

    def subscribe(self, *key_exprs: str, maxsize: int = DEFAULT_QUEUE, pulled: bool = False
                  ) -> Subscription:
        """Deliver every sample on keys matching any of ``key_exprs`` to one bounded
        queue; ``pulled``: the samples wait in Zenoh's ring of ``maxsize`` per key
        expression until read (:class:`~comms.transport.Pulled`)."""
        if pulled:
            return self._pulled(key_exprs, maxsize)
        sub = Subscription(self._loop, maxsize)

        def on_sample(sample: Any) -> None:
            sub.push_threadsafe(Delivery(str(sample.key_expr), sample.payload.to_bytes()))

        for key_expr in key_exprs:
            self._subscriber(key_expr, zenoh.handlers.Callback(on_sample, indirect=False))
        self._subs.append(sub)
        return sub

    def _subscriber(self, key_expr: str, handler: Any) -> Any:
        """A subscriber of ``key_expr`` with ``handler``, undeclared at :meth:`close`."""
        try:
            subscriber = self._session.declare_subscriber(key_expr, handler)
        except zenoh.ZError as exc:
            raise TransportError(f"cannot subscribe to {key_expr}: {_said(exc)}") from exc
        self._declared.append(subscriber)
        return subscriber

    def _pulled(self, key_exprs: tuple[str, ...], maxsize: int) -> Subscription:
        rings = [self._subscriber(key_expr, zenoh.handlers.RingChannel(maxsize))
                 for key_expr in key_exprs]

        def fetch() -> list[Delivery]:
            return [Delivery(str(sample.key_expr), sample.payload.to_bytes())
                    for ring in rings for sample in iter(ring.try_recv, None)]

        sub = Pulled(self._loop, fetch, maxsize)
        self._subs.append(sub)
        return sub

    def declare_token(self, key: str) -> _ZenohToken:
        """Declare a liveliness token on ``key``."""
        try:
            token = _ZenohToken(self._session.liveliness().declare_token(key))
        except zenoh.ZError as exc:
            raise TransportError(f"cannot declare token {key}: {_said(exc)}") from exc
        self._tokens.append(token)
        return token

    async def present_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """The keys of the liveliness tokens on ``key_expr`` present now (asked of the
        network, up to ``timeout_s``)."""

        def ask() -> list[str]:
            replies = self._session.liveliness().get(key_expr, timeout=timeout_s)
            return [str(r.ok.key_expr) for r in replies if r.ok is not None]

        try:
            return await asyncio.to_thread(ask)
        except zenoh.ZError as exc:
            raise TransportError(f"cannot ask for tokens {key_expr}: {_said(exc)}") from exc

    def watch_tokens(self, key_expr: str, maxsize: int = DEFAULT_QUEUE) -> Subscription:
        """Deliver liveliness changes on ``key_expr``, present tokens first."""
        sub = Subscription(self._loop, maxsize)

        def on_change(sample: Any) -> None:
            alive = sample.kind != zenoh.SampleKind.DELETE
            sub.push_threadsafe(Delivery(str(sample.key_expr), b"", alive))

        try:
            self._declared.append(
                self._session.liveliness().declare_subscriber(key_expr, on_change, history=True)
            )
        except zenoh.ZError as exc:
            raise TransportError(f"cannot watch tokens {key_expr}: {_said(exc)}") from exc
        self._subs.append(sub)
        return sub

    def close(self) -> None:
        """Undeclare every subscriber, token and publisher, then close the session."""
        if self._session is None:
            return
        for sub in self._subs:
            sub.closed = True
        for token in self._tokens:
            token.close()
        for entity in [*self._declared, *self._publishers.values()]:
            try:
                entity.undeclare()
            except zenoh.ZError as exc:
                log.debug("undeclare failed: %s", exc)
        self._declared.clear()
        self._publishers.clear()
        session, self._session = self._session, None
        try:
            session.close()
        except zenoh.ZError as exc:
            log.debug("session close failed: %s", exc)

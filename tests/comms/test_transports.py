"""Both transports behind one interface: the in-memory twin and real Zenoh on loopback."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from contextlib import AsyncExitStack, asynccontextmanager
from typing import Any

import pytest

from comms.memory import MemoryHub, MemoryTransport
from comms.session import SessionConfig
from comms.transport import WAKE, Delivery, Subscription, Transport
from comms.zenoh_transport import ZenohTransport

Pair = Callable[[], Any]


@asynccontextmanager
async def memory_pair(endpoint: str) -> AsyncIterator[tuple[Transport, Transport]]:
    hub = MemoryHub()
    a, b = MemoryTransport(hub), MemoryTransport(hub)
    try:
        yield a, b
    finally:
        a.close()
        b.close()


@asynccontextmanager
async def zenoh_pair(endpoint: str) -> AsyncIterator[tuple[Transport, Transport]]:
    async with AsyncExitStack() as stack:
        a = await stack.enter_async_context(
            ZenohTransport.open(SessionConfig(listen=(endpoint,))))
        b = await stack.enter_async_context(
            ZenohTransport.open(SessionConfig(connect=(endpoint,))))
        yield a, b


PAIRS = {"memory": memory_pair, "zenoh": zenoh_pair}


async def _next(sub: Subscription, timeout: float = 5.0) -> Delivery:
    return await asyncio.wait_for(sub.get(), timeout)


async def _settle(pub: Transport, key: str, sub: Subscription) -> None:
    """Publish until the first sample arrives: a subscription's declaration travels too."""
    for _ in range(200):
        pub.publish(key, b"probe")
        await asyncio.sleep(0.01)
        if sub.pending():
            await asyncio.sleep(0.1)  # let probes still in flight land, then drop them
            while sub.get_nowait() is not None:
                pass
            return
    raise AssertionError("subscription never matched")


@pytest.mark.parametrize("kind", sorted(PAIRS))
async def test_publish_subscribe_in_order(kind: str, free_endpoint: str, run_id: str) -> None:
    async with PAIRS[kind](free_endpoint) as (a, b):
        sub = b.subscribe(f"{run_id}/**")
        await _settle(a, f"{run_id}/probe", sub)
        for k in range(100):
            a.publish(f"{run_id}/x/{k % 3}", k.to_bytes(2, "big"))
        got = [await _next(sub) for _ in range(100)]
        assert [int.from_bytes(d.payload, "big") for d in got] == list(range(100))
        assert got[4].key == f"{run_id}/x/1"
        other = b.subscribe(f"{run_id}-other/**")
        a.publish(f"{run_id}/x/0", b"z")
        await _next(sub)
        assert other.pending() == 0


@pytest.mark.parametrize("kind", sorted(PAIRS))
async def test_a_delivery_says_whether_other_receivers_share_its_bytes(
        kind: str, free_endpoint: str, run_id: str) -> None:
    """In memory, every subscription of a publication is handed the same bytes object (and
    says so); over a network each receiver's bytes are its own."""
    async with PAIRS[kind](free_endpoint) as (a, b):
        first, second = b.subscribe(f"{run_id}/x"), b.subscribe(f"{run_id}/*")
        await _settle(a, f"{run_id}/x", first)
        while second.get_nowait() is not None:
            pass
        a.publish(f"{run_id}/x", b"payload")
        one, two = await _next(first), await _next(second)
        assert one.payload == two.payload == b"payload"
        assert one.shared is two.shared is (kind == "memory")
        assert (one.payload is two.payload) is (kind == "memory")


@pytest.mark.parametrize("kind", sorted(PAIRS))
async def test_advertised_keys_publish_as_any(kind: str, free_endpoint: str, run_id: str
                                              ) -> None:
    """A key made ready ahead (twice, both ways) publishes as one that is not."""
    async with PAIRS[kind](free_endpoint) as (a, b):
        sub = b.subscribe(f"{run_id}/**")
        for remote_only in (False, True, True):
            a.advertise(f"{run_id}/ahead", remote_only=remote_only)
        await _settle(a, f"{run_id}/probe", sub)
        a.publish(f"{run_id}/ahead", b"1")
        a.publish(f"{run_id}/ahead", b"2", remote_only=True)
        assert [(await _next(sub)).payload for _ in range(2)] == [b"1", b"2"]


@pytest.mark.parametrize("kind", sorted(PAIRS))
async def test_full_queue_counts_drops(kind: str, free_endpoint: str, run_id: str) -> None:
    async with PAIRS[kind](free_endpoint) as (a, b):
        sub = b.subscribe(f"{run_id}/**", maxsize=10)
        await _settle(a, f"{run_id}/probe", sub)
        base = sub.received
        for k in range(50):
            a.publish(f"{run_id}/k", bytes([k]))
        for _ in range(500):
            if sub.received - base + sub.dropped >= 50:
                break
            await asyncio.sleep(0.01)
        assert sub.received - base == 10
        assert sub.dropped == 40
        assert [(await _next(sub)).payload for _ in range(10)] == [bytes([k]) for k in range(10)]


@pytest.mark.parametrize("kind", sorted(PAIRS))
async def test_pulled_subscription_in_order_and_woken(kind: str, free_endpoint: str,
                                                      run_id: str) -> None:
    """A pulled subscription gives what was published, in order, when read; a reader
    waiting for more gets it as it comes, and a wake ends its wait at once."""
    async with PAIRS[kind](free_endpoint) as (a, b):
        sub = b.subscribe(f"{run_id}/s/*", f"{run_id}/a/*", pulled=True)
        await _settle(a, f"{run_id}/s/probe", sub)
        base = sub.received
        for k in range(30):
            a.publish(f"{run_id}/{'sa'[k % 2]}/{k % 3}", bytes([k]))
        await asyncio.wait_for(sub.wait(30), 5.0)
        got = sub.take()
        assert sorted(d.payload for d in got) == [bytes([k]) for k in range(30)]
        assert [d.payload for d in got if d.key.startswith(f"{run_id}/s/")] == [
            bytes([k]) for k in range(0, 30, 2)]  # in order on each key expression
        assert sub.received - base == 30
        later = asyncio.get_running_loop().call_later(0.05, a.publish, f"{run_id}/a/0", b"late")
        await asyncio.wait_for(sub.wait(), 5.0)
        assert [d.payload for d in sub.take()] == [b"late"]
        later.cancel()
        asyncio.get_running_loop().call_later(0.05, sub.wake)
        t0 = asyncio.get_running_loop().time()
        await asyncio.wait_for(sub.wait(), 5.0)
        assert asyncio.get_running_loop().time() - t0 < 4.0
        assert sub.get_nowait() is WAKE


async def test_pulled_ring_keeps_the_newest(free_endpoint: str, run_id: str) -> None:
    """Over Zenoh, what a pulled subscription's ring cannot hold is dropped there, the
    oldest first; the newest are read, in order."""
    async with zenoh_pair(free_endpoint) as (a, b):
        sub = b.subscribe(f"{run_id}/**", maxsize=10, pulled=True)
        await _settle(a, f"{run_id}/probe", sub)
        sent = [bytes([k]) for k in range(50)] + [b"end"]
        for payload in sent:
            a.publish(f"{run_id}/k", payload)
        await asyncio.sleep(0.5)  # nothing read meanwhile: the ring overflows
        got: list[bytes] = []
        for _ in range(500):
            got += [d.payload for d in sub.take()]
            if got and got[-1] == b"end":
                break
            await asyncio.sleep(0.01)
        assert 10 <= len(got) < len(sent)
        assert got == sent[-len(got):]  # the oldest dropped; the rest in order
        assert sub.dropped == 0  # dropped by the ring, not by the queue


@pytest.mark.parametrize("kind", sorted(PAIRS))
async def test_tokens_appear_and_disappear(kind: str, free_endpoint: str, run_id: str) -> None:
    async with PAIRS[kind](free_endpoint) as (a, b):
        early = a.declare_token(f"{run_id}/alive/early")
        watch = b.watch_tokens(f"{run_id}/alive/*")
        first = await _next(watch)
        assert (first.key, first.alive) == (f"{run_id}/alive/early", True)
        late = a.declare_token(f"{run_id}/alive/late")
        d = await _next(watch)
        assert (d.key, d.alive) == (f"{run_id}/alive/late", True)
        early.close()
        d = await _next(watch)
        assert (d.key, d.alive) == (f"{run_id}/alive/early", False)
        late.close()


async def test_closing_a_session_withdraws_its_tokens(free_endpoint: str, run_id: str) -> None:
    async with ZenohTransport.open(SessionConfig(listen=(free_endpoint,))) as a:
        watch = a.watch_tokens(f"{run_id}/alive/*")
        async with ZenohTransport.open(SessionConfig(connect=(free_endpoint,))) as b:
            b.declare_token(f"{run_id}/alive/b")
            assert (await _next(watch)).alive
        assert not (await _next(watch)).alive


def test_bad_endpoints_are_refused() -> None:
    with pytest.raises(ValueError, match="PROTOCOL/ADDRESS"):
        SessionConfig(connect=("127.0.0.1:7447",))


def test_a_session_drops_oversized_messages_and_a_router_never_blocks() -> None:
    import json as json_

    from comms.zenoh_transport import zenoh_config

    conf = json_.loads(str(zenoh_config(SessionConfig(mode="router", max_message_bytes=8192))))
    (size,) = conf["low_pass_filter"]
    assert size["size_limit"] == 8192 and size["flows"] == ["ingress"]
    assert conf["qos"]["network"][0]["overwrite"]["congestion_control"] == "drop"

"""The codec: round trips (hypothesis) and every way a payload can be malformed."""

from __future__ import annotations

import contextlib
import math
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from comms.codec import MAX_PAYLOAD_BYTES, decode, encode
from comms.errors import MalformedMessage
from comms.messages import (
    SCHEMA_VERSION,
    Action,
    EpisodeEnd,
    Info,
    LinkReport,
    Observation,
    Relayed,
    Share,
    Shutdown,
    Start,
)

finite = st.floats(-1e9, 1e9, allow_nan=False, allow_infinity=False)
vec = st.tuples(finite, finite).map(lambda v: np.array(v))
ids = st.integers(0, 4095)
ticks = st.integers(0, 10_000_000)
names = st.from_regex(r"[a-z_][a-z0-9_]{0,10}", fullmatch=True)
arrays = st.one_of(
    vec,
    st.lists(st.integers(-2**31, 2**31 - 1), max_size=8).map(lambda v: np.array(v, "<i8")),
    st.lists(st.booleans(), max_size=8).map(lambda v: np.array(v, dtype=bool)),
)
payloads = st.dictionaries(
    names, st.one_of(finite, st.integers(-2**40, 2**40), st.booleans(), st.text(max_size=8),
                     arrays), max_size=6)
tagged = {"schema_name": st.sampled_from(["honeypot", "matrix", "pkg.mod:attr"]),
          "schema_version": st.integers(0, 9), "episode": st.integers(0, 1000), "tick": ticks,
          "agent": ids, "data": payloads}

messages = st.one_of(
    st.builds(Observation, **tagged),
    st.builds(Share, **tagged, relayed=st.lists(st.builds(
        Relayed, tick=ticks, agent=ids, data=payloads, said_ahead=st.booleans()),
        max_size=3).map(tuple), said_ahead=st.booleans()),
    st.builds(Action, **tagged, report=payloads, stale_peers=st.integers(0, 100),
              heard=st.lists(st.tuples(ids, ticks, st.booleans()), max_size=5).map(tuple),
              joined=st.booleans(), checkpoint_tick=st.integers(-1, 99)),
    st.builds(Start, episode=st.integers(0, 1000), seed=st.integers(0, 2**32)),
    st.builds(EpisodeEnd, episode=st.integers(0, 1000), ticks=ticks),
    st.builds(Shutdown, complete=st.booleans(), reason=st.text(max_size=40)),
    st.builds(Info, run=st.just("r"), scenario=st.just("honeypot"),
              schema_name=st.just("honeypot"), schema_version=st.just(1),
              n_agents=st.integers(1, 64), episodes=st.integers(1, 9),
              seed=st.integers(0, 99), world=st.just({"n_agents": 4}), learner=st.just({})),
)


def _same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and np.array_equal(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(
            _same(a[k], b[k]) for k in a)
    if isinstance(a, tuple) and a and isinstance(a[0], Relayed):
        return isinstance(b, tuple) and len(a) == len(b) and all(
            _same(x.data, y.data) and (x.tick, x.agent, x.said_ahead) == (
                y.tick, y.agent, y.said_ahead)
            for x, y in zip(a, b, strict=True))
    return a == b and type(a) is type(b)


@given(messages)
def test_round_trip(msg: Any) -> None:
    back = decode(encode(msg))
    assert type(back) is type(msg)
    for name in type(msg).__struct_fields__:
        assert _same(getattr(msg, name), getattr(back, name)), name


def test_wire_format_is_plain_msgpack() -> None:
    """Any msgpack library decodes a message with the README's table of fields."""
    raw = msgpack.unpackb(encode(Share(schema_name="honeypot", schema_version=1, episode=0,
                                       tick=5, agent=2, data={"ft": np.array([1.5, -2.0]),
                                                              "heading": 9})))
    assert raw["kind"] == "state" and raw["v"] == SCHEMA_VERSION
    assert (raw["schema_name"], raw["schema_version"]) == ("honeypot", 1)
    ft = raw["data"]["ft"]
    assert ft["dtype"] == "<f8" and ft["shape"] == [2]
    assert np.frombuffer(ft["data"], "<f8").tolist() == [1.5, -2.0]
    assert raw["data"]["heading"] == 9


def _obs_dict(**data: object) -> dict[str, object]:
    m = Observation(schema_name="honeypot", schema_version=1, episode=0, tick=1, agent=0,
                    data={"ship": np.zeros(2), "gamma": 0.0})
    d = dict(msgpack.unpackb(encode(m)))
    d["data"] = {**d["data"], **data}
    return d


def _vec(values: list[float], dtype: str = "<f8") -> dict[str, object]:
    return {"dtype": dtype, "shape": [len(values)],
            "data": np.array(values, dtype=dtype).tobytes()}


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"\xc1", "msgpack"),
        (msgpack.packb([1, 2]), "not_a_map"),
        (msgpack.packb({"kind": "nope", "v": 1}), "kind"),
        (msgpack.packb({**_obs_dict(), "v": 1}), "version"),
        (msgpack.packb({**_obs_dict(), "tick": -1}), "schema"),
        (msgpack.packb({**_obs_dict(), "extra": 1}), "schema"),
        (msgpack.packb(_obs_dict(gamma=math.nan)), "schema"),
        (msgpack.packb(_obs_dict(ship=_vec([math.inf, 0.0]))), "schema"),
        (msgpack.packb(_obs_dict(ship={**_vec([0.0, 0.0]), "data": b"x" * 8})), "schema"),
        (msgpack.packb(_obs_dict(ship={**_vec([0.0, 0.0]), "dtype": ">c16"})), "schema"),
        (msgpack.packb(_obs_dict(ship={**_vec([0.0, 0.0]), "shape": [1 << 20, 1 << 20]})),
         "schema"),
        (msgpack.packb(_obs_dict(**{"not a name": 1.0})), "schema"),
        (msgpack.packb(_obs_dict(ship=[1.0, 2.0])), "schema"),
        (msgpack.packb({**_obs_dict(), "schema_name": "bad name!"}), "schema"),
        (b"\x00" * (MAX_PAYLOAD_BYTES + 1), "oversized"),
    ],
)
def test_malformed_payloads_name_the_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(MalformedMessage) as exc:
        decode(payload, "decoynet/v1/r/world/obs/0")
    assert exc.value.reason == reason
    assert exc.value.key == "decoynet/v1/r/world/obs/0"


@given(st.binary(max_size=300))
def test_random_bytes_never_escape_as_another_error(payload: bytes) -> None:
    with contextlib.suppress(MalformedMessage):
        decode(payload)


def test_the_same_bytes_kept_decode_to_the_same_message_once() -> None:
    wire = encode(Share(schema_name="s", schema_version=1, episode=0, tick=3, agent=1,
                        data={"x": 1.0}))
    first = decode(wire, keep=True)
    assert decode(wire, keep=True) is first
    copy = bytes(bytearray(wire))  # equal bytes, another object: decoded again
    assert (copy is not wire and decode(copy, keep=True) is not first
            and decode(copy, keep=True) == first)
    with pytest.raises(MalformedMessage):  # a failure is never kept
        decode(wire[:-1], keep=True)
    with pytest.raises(MalformedMessage):
        decode(wire[:-1], keep=True)


def test_bytes_not_kept_decode_anew_each_time() -> None:
    """A network's bytes reach one receiver: what they decode to is not kept for others."""
    wire = encode(Share(schema_name="s", schema_version=1, episode=0, tick=4, agent=1,
                        data={"x": 2.0}))
    first = decode(wire)
    assert decode(wire) is not first and decode(wire) == first
    assert decode(wire, keep=True) is not first  # nor found later by a receiver that keeps


def test_no_field_of_a_message_takes_an_infinity() -> None:
    wire = msgpack.unpackb(encode(LinkReport(episode=0, agent=1, rows=())))
    for bad in (math.inf, -math.inf, math.nan):
        with pytest.raises(MalformedMessage, match=r"rss_mib: Expected `float`"):
            decode(msgpack.packb({**wire, "rss_mib": bad}))

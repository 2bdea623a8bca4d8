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
from comms.messages import Action, AgentState, EpisodeEnd, Info, Observation, Shutdown, Start

finite = st.floats(-1e9, 1e9, allow_nan=False, allow_infinity=False)
vec = st.tuples(finite, finite).map(lambda v: np.array(v))
ids = st.integers(0, 4095)
ticks = st.integers(0, 10_000_000)


def _state(**kw: object) -> dict[str, object]:
    return kw


messages = st.one_of(
    st.builds(Observation, episode=st.integers(0, 1000), tick=ticks, agent=ids, ship=vec,
              honeypot=vec, ft=vec, heading=st.integers(0, 359), attacker=vec, gamma=finite,
              los=finite),
    st.builds(AgentState, episode=st.integers(0, 1000), tick=ticks, agent=ids, ft=vec,
              heading=st.integers(0, 359), attacker=vec, gamma=finite, los=finite),
    st.builds(Action, episode=st.integers(0, 1000), tick=ticks, agent=ids,
              heading=st.integers(0, 359), reward=st.none() | finite,
              max_regret=st.none() | finite, fallback=st.booleans(),
              stale_peers=st.integers(0, 100)),
    st.builds(Start, episode=st.integers(0, 1000), seed=st.integers(0, 2**32)),
    st.builds(EpisodeEnd, episode=st.integers(0, 1000), ticks=ticks),
    st.builds(Shutdown, complete=st.booleans(), reason=st.text(max_size=40)),
    st.builds(Info, run=st.just("r"), n_agents=st.integers(1, 64), episodes=st.integers(1, 9),
              seed=st.integers(0, 99), world=st.just({"n_agents": 4}), learner=st.just({})),
)


def _same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and np.array_equal(a, b)
    return a == b


@given(messages)
def test_round_trip(msg: Any) -> None:
    back = decode(encode(msg))
    assert type(back) is type(msg)
    for name in type(msg).model_fields:
        assert _same(getattr(msg, name), getattr(back, name)), name


def test_wire_format_is_plain_msgpack() -> None:
    """Any msgpack library decodes a message with the README's table of fields."""
    raw = msgpack.unpackb(encode(AgentState(episode=0, tick=5, agent=2, ft=np.array([1.5, -2.0]),
                                            heading=9, attacker=np.array([3.0, 4.0]),
                                            gamma=0.5, los=0.25)))
    assert raw["kind"] == "state" and raw["v"] == 1
    assert raw["ft"]["dtype"] == "<f8" and raw["ft"]["shape"] == [2]
    assert np.frombuffer(raw["ft"]["data"], "<f8").tolist() == [1.5, -2.0]


def _obs_dict() -> dict[str, object]:
    m = Observation(episode=0, tick=1, agent=0, ship=np.zeros(2), honeypot=np.ones(2),
                    ft=np.zeros(2), heading=9, attacker=np.ones(2), gamma=0.0, los=0.0)
    return dict(m.model_dump(mode="python"))


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"\xc1", "msgpack"),
        (msgpack.packb([1, 2]), "not_a_map"),
        (msgpack.packb({"kind": "nope", "v": 1}), "kind"),
        (msgpack.packb({**_obs_dict(), "v": 2}), "version"),
        (msgpack.packb({**_obs_dict(), "tick": -1}), "schema"),
        (msgpack.packb({**_obs_dict(), "extra": 1}), "schema"),
        (msgpack.packb({**_obs_dict(), "gamma": math.nan}), "schema"),
        (msgpack.packb({**_obs_dict(), "ship": {"dtype": "<f8", "shape": [2],
                                                "data": np.array([math.inf, 0.0]).tobytes()}}),
         "schema"),
        (msgpack.packb({**_obs_dict(), "ship": {"dtype": "<f4", "shape": [2], "data": b"x" * 8}}),
         "schema"),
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

"""Pure codec: messages to msgpack bytes and back, with errors that say what was wrong."""

from __future__ import annotations

from typing import Any

import msgpack
from pydantic import ValidationError

from comms.errors import MalformedMessage
from comms.messages import (
    KINDS,
    MESSAGE_ADAPTER,
    SCHEMA_VERSION,
    Message,
    Tagged,
    field_defaults,
)
from comms.payload import to_wire

#: Payloads larger than this are refused before decoding.
MAX_PAYLOAD_BYTES = 1 << 20

#: How many decoded messages :func:`decode` keeps by their bytes.
DECODED_KEPT = 256
_decoded: dict[bytes, Message] = {}


def encode(message: Message) -> bytes:
    """A message as msgpack bytes."""
    packed: bytes = msgpack.packb(message.model_dump(mode="python"), use_bin_type=True)
    return packed


def pack(model: type[Tagged], **fields: Any) -> bytes:
    """``encode(model(**fields))`` byte for byte, without building the model: the hot path
    of every tick's observations, shares and actions, whose payloads the receiver
    validates."""
    wire: dict[str, Any] = {}
    for name, default in field_defaults(model)[0].items():
        value = fields.get(name, default)
        if name in ("data", "report") or (name == "forecast" and value is not None):
            value = to_wire(value)
        elif name == "relayed":
            value = [{"tick": r.tick, "agent": r.agent, "data": to_wire(r.data),
                      "said_ahead": r.said_ahead} for r in value]
        wire[name] = value
    packed: bytes = msgpack.packb(wire, use_bin_type=True)
    return packed


def decode(payload: bytes, key: str = "") -> Message:
    """Decode and validate one message.

    The same bytes decode to the same (immutable) message, once: in one process every
    receiver of a publication (the world and the peers over the in-memory transport) gets
    the same bytes, and so the message decoded by the first.

    Raises:
        MalformedMessage: with ``reason`` one of ``oversized``, ``msgpack``, ``not_a_map``,
            ``kind``, ``version``, ``schema``.
    """
    known = _decoded.get(payload)
    if known is not None:
        return known
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise MalformedMessage(key, "oversized", f"{len(payload)} bytes")
    try:
        data: Any = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise MalformedMessage(key, "msgpack", str(exc)) from exc
    if not isinstance(data, dict):
        raise MalformedMessage(key, "not_a_map", type(data).__name__)
    if data.get("kind") not in KINDS:
        raise MalformedMessage(key, "kind", repr(data.get("kind"))[:80])
    if data.get("v") != SCHEMA_VERSION:
        raise MalformedMessage(key, "version", repr(data.get("v"))[:80])
    try:
        message = MESSAGE_ADAPTER.validate_python(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise MalformedMessage(key, "schema", f"{where}: {first['msg']}") from exc
    if len(_decoded) >= DECODED_KEPT:
        _decoded.clear()
    _decoded[payload] = message
    return message

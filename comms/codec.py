"""Pure codec: messages to msgpack bytes and back, with errors that say what was wrong."""

from __future__ import annotations

import re
from typing import Any

import msgpack
import msgspec

from comms.errors import MalformedMessage
from comms.messages import KINDS, SCHEMA_NAME, SCHEMA_VERSION, Action, Message, Share, Tagged
from comms.payload import arrays_from_wire, from_wire, numpy_to_wire
from comms.transport import Delivery

#: Payloads larger than this are refused before decoding.
MAX_PAYLOAD_BYTES = 1 << 20

#: How many decoded messages :func:`decode` keeps at most, by their bytes object.
DECODED_KEPT = 256
#: id(bytes) → the bytes (so that the id is not another's while kept), and their message.
_decoded: dict[int, tuple[bytes, Message]] = {}


_ENCODER = msgspec.msgpack.Encoder(enc_hook=numpy_to_wire)
_DECODER = msgspec.msgpack.Decoder(Message)
_AT = re.compile(r"^(.*?)(?: - at `\$\.?(.*)`)?$", re.DOTALL)
_SCHEMA_NAME = re.compile(SCHEMA_NAME)
_KNOWN_SCHEMAS: set[str] = set()  # schema names already checked (a run uses one)


def encode(message: Message) -> bytes:
    """A message as msgpack bytes (the hot path of every tick: a struct made in process
    is trusted, and its receivers check it)."""
    return _ENCODER.encode(message)


def decode(payload: bytes, key: str = "", keep: bool = False) -> Message:
    """Decode and validate one message.

    With ``keep`` (bytes that other receivers in this process are handed too: every
    receiver of a publication over the in-memory transport, :attr:`~comms.transport.
    Delivery.shared`), the same bytes object decodes to the same (immutable) message,
    once: the first decodes it, the others get its message. Known by identity, not by
    value: hashing bytes would cost their every byte. Bytes from a network are new each
    time and never kept: keeping the last messages of a network for nothing held memory
    that each tick's other work needed (a run over Zenoh took 3-6 % more CPU a tick).

    Raises:
        MalformedMessage: with ``reason`` one of ``oversized``, ``msgpack``, ``not_a_map``,
            ``kind``, ``version``, ``schema``.
    """
    if keep:
        known = _decoded.get(id(payload))
        if known is not None and known[0] is payload:
            return known[1]
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise MalformedMessage(key, "oversized", f"{len(payload)} bytes")
    try:
        message = _DECODER.decode(payload)
    except msgspec.DecodeError as exc:
        raise _refused(payload, key, exc) from exc
    if isinstance(message, Tagged):
        if message.schema_name not in _KNOWN_SCHEMAS:
            _check_schema_name(message.schema_name, key)
        try:
            _payloads_from_wire(message)
        except ValueError as exc:
            raise MalformedMessage(key, "schema", f"data: {exc}") from exc
    if keep:
        if len(_decoded) >= DECODED_KEPT:
            _decoded.clear()
        _decoded[id(payload)] = (payload, message)
    return message


def decode_delivery(d: Delivery) -> Message:
    """The message a transport delivered (:func:`decode` of its payload, kept for the other
    receivers where they share its bytes); raises as :func:`decode`."""
    return decode(d.payload, d.key, d.shared)


def _check_schema_name(name: str, key: str) -> None:
    """Raise :class:`MalformedMessage` (``schema``) for a schema name that breaks
    :data:`~comms.messages.SCHEMA_NAME`; remember one that does not."""
    if not _SCHEMA_NAME.match(name):
        raise MalformedMessage(key, "schema",
                               f"schema_name: Expected `str` matching regex {SCHEMA_NAME!r}")
    if len(_KNOWN_SCHEMAS) < 1024:
        _KNOWN_SCHEMAS.add(name)


def _payloads_from_wire(message: Tagged) -> None:
    """The arrays of a decoded message's payloads checked and made NumPy arrays, in place
    (:func:`~comms.payload.arrays_from_wire`; the rest of each payload the decoder
    checked); raises ValueError."""
    arrays_from_wire(message.data)
    if isinstance(message, Action):
        if message.report:
            arrays_from_wire(message.report)
        if message.forecast is not None:
            arrays_from_wire(message.forecast)
    if isinstance(message, Action | Share):
        for r in message.relayed:
            arrays_from_wire(r.data)


def _refused(payload: bytes, key: str, exc: msgspec.DecodeError) -> MalformedMessage:
    """Why ``payload`` did not decode, by the first rule of the envelope it breaks (a
    refusal's path only: the bytes are read again as plain msgpack)."""
    try:
        data: Any = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as plain:  # msgpack raises several unrelated types
        return MalformedMessage(key, "msgpack", str(plain))
    if not isinstance(data, dict):
        return MalformedMessage(key, "not_a_map", type(data).__name__)
    if data.get("kind") not in KINDS:
        return MalformedMessage(key, "kind", repr(data.get("kind"))[:80])
    if data.get("v") != SCHEMA_VERSION:
        return MalformedMessage(key, "version", repr(data.get("v"))[:80])
    match = _AT.match(str(exc))
    what, where = (match.group(1), match.group(2)) if match else (str(exc), None)
    if where is not None and where.endswith("[...]"):  # in a payload: which field, and why
        what = _payload_refusal(data, where.removesuffix("[...]")) or what
        where = where.removesuffix("[...]")
    return MalformedMessage(key, "schema", f"{where}: {what}" if where else what)


def _payload_refusal(message: dict[Any, Any], path: str) -> str | None:
    """Why the payload at ``path`` (``data``, ``forecast``, ``relayed[0].data``, ...) of a
    refused message is refused, by the rules of :func:`~comms.payload.from_wire`, which
    name the field (the decoder's own reason does not)."""
    value: Any = message
    for part in re.findall(r"[^.\[\]]+", path):
        try:
            value = value[int(part)] if part.isdigit() else value[part]
        except (KeyError, IndexError, TypeError):
            return None
    try:
        from_wire(value)
    except ValueError as why:
        return str(why)
    return None

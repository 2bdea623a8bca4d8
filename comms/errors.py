"""Errors of the comms package.

::

    CommsError
    ├── MalformedMessage     bytes that do not decode to a valid message (key, reason)
    └── TransportError       the transport failed (wraps zenoh.ZError and friends)
"""

from __future__ import annotations


class CommsError(Exception):
    """Base class of every comms error."""


class MalformedMessage(CommsError):
    """A payload that is not a valid message.

    Attributes:
        key: the key it arrived on ("" when unknown).
        reason: a short, countable reason (``"msgpack"``, ``"schema"``, ``"kind"``, ...).
        detail: a human-readable explanation.
    """

    def __init__(self, key: str, reason: str, detail: str = "") -> None:
        super().__init__(f"malformed message on {key or '?'}: {reason}: {detail}")
        self.key = key
        self.reason = reason
        self.detail = detail


class TransportError(CommsError):
    """A transport operation failed."""

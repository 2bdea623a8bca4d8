"""The root of decoynet's errors, and those of the comms package.

::

    DecoynetError            what decoynet raises on purpose: a mistake in what it was
    │                        asked, or a failure outside it; said in one line
    ├── ScenarioFailed       the scenario's own code raised (scenario, function, error)
    ├── UsageError           a setting refused (a run id, an event loop), also a ValueError
    └── CommsError
        ├── MalformedMessage bytes that do not decode to a valid message (key, reason)
        └── TransportError   the transport failed (wraps zenoh.ZError and friends)

Every package's errors derive from :class:`DecoynetError`; any other exception that
reaches the command line is a bug in decoynet, shown with its traceback.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Hashable


class DecoynetError(Exception):
    """Base class of every error decoynet raises on purpose."""


class ScenarioFailed(DecoynetError):
    """The scenario's own code raised: a bug of the scenario's, not of decoynet's.

    Attributes:
        scenario: the scenario as configured (a built-in name or ``module:attribute``).
        function: where it raised (``import``, ``World.step``, ``Agent.act``, ...).
        error: what it raised (also the ``__cause__``).
    """

    def __init__(self, scenario: str, function: str, error: BaseException) -> None:
        super().__init__(f"the scenario {scenario!r} failed in its {function}: "
                         f"{type(error).__name__}: {error}")
        self.scenario, self.function, self.error = scenario, function, error


class UsageError(DecoynetError, ValueError):
    """A setting that decoynet refuses; the message names it and what is allowed."""


class CommsError(DecoynetError):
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


#: How many refusals of a payload's content a process logs per sender and reason, with
#: what was wrong (the rest are counted).
TOLD_PER_SENDER = 3


def tell_again(told: Counter[Hashable], about: Hashable) -> str | None:
    """Count one more refusal ``about`` (a sender, or a sender and reason): None once it
    has been logged :data:`TOLD_PER_SENDER` times, else what to end its line with."""
    told[about] += 1
    if told[about] > TOLD_PER_SENDER:
        return None
    return "; more of these are counted, not logged" if told[about] == TOLD_PER_SENDER else ""


def count_malformed(counts: Counter[str], exc: MalformedMessage, log: logging.Logger) -> None:
    """Count ``exc`` under its reason; log it at the 1st, 10th, 100th, ... of that reason,
    so that a flood of bad input is counted in full but not written out line by line."""
    counts[exc.reason] += 1
    n = counts[exc.reason]
    if n == 10 ** (len(str(n)) - 1):
        log.warning("%s%s", exc, "" if n == 1 else f" ({n} {exc.reason} refusals so far)")

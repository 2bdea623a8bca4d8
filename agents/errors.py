"""Errors of an agent process.

::

    WorldGone       the world process left before the run ended
    BadAssignment   asked to host an agent the run lacks, or one another process hosts
    WrongRun        the world reached serves another run
"""

from __future__ import annotations

from comms.errors import DecoynetError


class WorldGone(DecoynetError, RuntimeError):
    """The world process disappeared before the run ended."""


class BadAssignment(DecoynetError, ValueError):
    """This process was asked to host an agent the run does not have, or one that another
    process already hosts."""


class WrongRun(DecoynetError):
    """The world this process reached serves another run."""

"""Errors of the world package.

::

    WorldError      a state or an action that the dynamics cannot take
    NotReady        not every agent became ready in time
    TeamGone        every agent left mid-run and none came back in time
"""

from __future__ import annotations

from comms.errors import DecoynetError


class WorldError(DecoynetError, ValueError):
    """An invalid state or action was given to the dynamics."""


class NotReady(DecoynetError, TimeoutError):
    """Not every agent became ready in time."""


class TeamGone(DecoynetError, RuntimeError):
    """Every agent left in the middle of the run and none came back in time."""

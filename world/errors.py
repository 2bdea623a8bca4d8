"""Errors of the world package.

::

    WorldError      a state or an action that the dynamics cannot take
"""

from __future__ import annotations

from comms.errors import DecoynetError


class WorldError(DecoynetError, ValueError):
    """An invalid state or action was given to the dynamics."""

"""The world side of decoynet's runtime: the :class:`World` protocol every scenario's
world follows, and the world process that serves one (:mod:`world.node`: the handshake,
the ticks, lock-step or real time, the deadlines) and records it (:mod:`world.recorder`).
No scenario lives here: the built-in ones are in :mod:`experiments.scenarios`."""

from world.errors import WorldError
from world.protocol import World

__all__ = ["World", "WorldError"]

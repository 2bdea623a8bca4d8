"""The Honeypot Ambush world: pure, vectorised dynamics and geometry (no I/O)."""

from world.dynamics import Propagation, WorldState, initial, propagate, step
from world.errors import WorldError
from world.params import WorldParams

__all__ = ["Propagation", "WorldError", "WorldParams", "WorldState", "initial", "propagate", "step"]

"""decoynet's messaging: a scenario's payloads (:class:`Schema`, :class:`Field`), the
run's typed messages and their codec, the keys, the links' faults and topologies, and the
transports (Zenoh, the one module that imports it, and one in memory)."""

from comms.payload import Field, Payload, Schema

__all__ = ["Field", "Payload", "Schema"]

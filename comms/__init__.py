"""Messages, keys and transports between the world and the decoys."""

__all__: list[str] = []

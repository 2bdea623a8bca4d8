"""Messages, keys and transports between the world and the agents."""

__all__: list[str] = []

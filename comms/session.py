"""Session settings shared by every process: mode, endpoints, scouting, a config file."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from comms.codec import MAX_PAYLOAD_BYTES

_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/\S+$")


#: The largest message a session accepts, in bytes: by default the codec's own limit, far
#: above the largest message a run sends (the run's configuration, a few kB).
MessageLimit = Annotated[int, Field(ge=4096, le=MAX_PAYLOAD_BYTES)]

#: Zenoh's runtime on one thread, which hands its work to the application's: a process of
#: decoynet handles a few small messages per tick, and every hand-off between threads, or
#: between the two cores of a small machine, costs more than the message itself.
ONE_THREAD_RUNTIME = ("(rx:(handover:app),acc:(handover:app),tx:(handover:app),"
                      "net:(handover:app),app:(worker_threads:1))")


def use_one_thread_runtime() -> None:
    """Run Zenoh's runtime on one thread in this process and the processes it starts
    (:data:`ONE_THREAD_RUNTIME`; an explicit ``ZENOH_RUNTIME`` wins). For a process's
    entry point, before ``zenoh`` is imported: Zenoh reads it once."""
    os.environ.setdefault("ZENOH_RUNTIME", ONE_THREAD_RUNTIME)


#: How a process joins the Zenoh network.
Mode = Literal["peer", "client", "router"]


class SessionConfig(BaseModel):
    """How a process joins the Zenoh network.

    Attributes:
        mode: ``peer`` (default), ``client`` (through a router) or ``router``.
        listen: endpoints to listen on, such as ``tcp/127.0.0.1:7447``.
        connect: endpoints to connect to.
        multicast_scouting: discover peers by UDP multicast (off: explicit endpoints only).
        config_file: a Zenoh JSON5 config file, applied first; the fields above that are
            set override it.
        connect_timeout_s: how long a client keeps trying to reach its router before its
            session fails to open.
        max_message_bytes: Zenoh drops any larger message this session receives, before
            it reaches Python (at the world's session, the run's router, before it is
            forwarded to anyone).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Mode = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    config_file: Path | None = None
    connect_timeout_s: float = Field(default=30.0, gt=0.0)
    max_message_bytes: MessageLimit = MAX_PAYLOAD_BYTES

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        for ep in value:
            if not _ENDPOINT.match(ep):
                raise ValueError(
                    f"endpoint {ep!r} is not PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447"
                )
        return value
